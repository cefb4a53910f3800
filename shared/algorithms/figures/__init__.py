"""Figures of a session: latency, rate and loss statistics from message stamps, the mapping's quality per finger,
and the session summary built from them."""
