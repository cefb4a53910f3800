"""The lowest layer: errors, rotations, rates and schedules, the cache folder; imports nothing else of handmap's."""
