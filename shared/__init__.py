"""handmap's library: hand models, kinematics, mapping, messages and the plumbing the services share."""

__version__ = "0.1.0"
