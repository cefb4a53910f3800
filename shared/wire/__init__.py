"""What crosses a process boundary: messages, Zenoh keys and configuration, recordings (MCAP)."""
