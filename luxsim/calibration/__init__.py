"""Calibration and uncertainty engine (emcee) behind ``luxsim calibrate``."""
