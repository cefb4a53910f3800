"""Hand models: robot and human hands as kinematics (`hands`), the human hand's motions and keypoint layouts
(`human`). Above `core` only."""
