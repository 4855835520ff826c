"""Lab calibration and stochastic modelling of inertial sensors."""
