"""handmap's library, in layers; each imports only the layers below it (`tests/test_layers.py` checks it):

    apps        the CLI, the launcher, benchmarks, the evaluation, the Rerun views, the hand-folder check
    runtime     a node as a process: the service wrapper, observers, signals, CPU latency, heap
    nodes       the services' logic, transport-free, on a given clock (and the session figures they keep)
    wire        messages, Zenoh keys and configuration, recordings
    algorithms  mapping, keypoint fitting, simulation, figures
    models      hand models and kinematics, the human hand (motions, keypoint layouts)
    core        errors, rotations, rates and schedules, the cache folder

`services/` sits above all of them: each service adapts one node to Zenoh.
"""

__version__ = "0.1.0"
