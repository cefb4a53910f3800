"""`handmap eval`: the seed paper's Section 3 experiments on every target hand and mapping, in lock-step.

runner: one experiment on one hand with one mapping (PH frame → mapper → simulator → contacts → next frame);
hold: the grasp feedback (a PH finger stops when its TH finger touches the object);
metrics: the Figure 6 metrics over a run; suite: all runs and the sensitivity sweep, over worker processes;
results: results.json; chains, plots, report: the figures and report.md.
"""
