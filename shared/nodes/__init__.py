"""The services' logic as nodes: objects that take decoded messages and a time, and return messages to publish.

A node knows no transport, no thread and no wall clock: its service (`services/<name>/`) adapts it to Zenoh keys
and a real clock, and the evaluation drives the same nodes in lock-step on a simulated one (`shared.nodes.lockstep`).
Tests hit them in process, on a fake clock.
"""
