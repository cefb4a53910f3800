"""What a running process needs beyond its node's logic: the service wrapper (options, Zenoh session, liveliness,
signals), fixed-rate pacing, the CPU wakeup-latency request, heap trimming, and silencing C libraries' output."""
