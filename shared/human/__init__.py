"""What drives the primary (human) hand: the glove emulator's scripted motions, and real keypoints fitted to it."""
