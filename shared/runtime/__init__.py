"""What a running process needs beyond its node's logic: the service wrapper (options, Zenoh session, liveliness,
signals), observers, the CPU wakeup-latency request and heap trimming."""
