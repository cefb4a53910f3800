"""Real hand keypoints fitted to the paradigmatic hand (PH) every frame: the fit, its kernel, the pinch stage, the
One-Euro filter."""
