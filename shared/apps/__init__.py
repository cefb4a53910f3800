"""Applications on the library: the CLI, the launcher, benchmarks, the evaluation, the Rerun views."""
