"""The figures a session's metrics logger keeps from the messages it sees: latency, rates, loss, the mapping's
quality, the keypoint input's fit and pinch."""
