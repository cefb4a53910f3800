"""The target hand in PyBullet (`SimulatedHand`) and the objects each scenario places in front of it."""

from shared.algorithms.simulation.hand import Contact, SelfContact, SimulatedHand, SimulationSettings

__all__ = ["Contact", "SelfContact", "SimulatedHand", "SimulationSettings"]
