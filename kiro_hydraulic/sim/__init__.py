"""In-process engine: plant, estimator, inner and outer loops stepped in one loop, no DDS."""
