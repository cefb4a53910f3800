"""The `handmap` command line: one module per command group, registered in `main`.

The commands import the library inside their functions, not at module level: every command group is registered
at each start, and `handmap --help`, an option error or `handmap <service>` (which becomes the service's process)
must not pay for numpy, Pinocchio, PyBullet and Rerun (about a second on this project's machines). These imports
all point down the layers (`tests/test_layers.py` counts them as any other).
"""
