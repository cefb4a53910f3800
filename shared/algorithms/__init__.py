"""What handmap computes from the models: the mapping, the keypoint fit, the simulation, the figures."""
