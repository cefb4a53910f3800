"""The `handmap` command line: one module per command group, registered in `main`."""
