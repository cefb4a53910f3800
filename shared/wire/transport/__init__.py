"""Zenoh plumbing shared by every service: key expressions, session configuration, publishers with their QoS."""
