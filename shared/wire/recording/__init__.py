"""Sessions on disk: one MCAP file of every stream (protobuf, with schemas), its recovery, and reading it back."""
