"""Calibration and uncertainty engine (emcee) behind ``luxsim calibrate`` and the uncertainty checks
of the validation suite.

Modules, each with one job:

``priors``        Prior (1-D prior densities) and Parameter (one uncertain scalar)
``model``         ParameterModel: parameter vector -> reflectance spectra and flux scales
``predictor``     Predictor: two-fidelity sensor illuminance, one radiosity re-solve per call
``mcmc``          run_emcee (generic, runs to N >= 50 tau) and ChainResult
``posterior``     calibrate: posterior, chi-square and posterior predictive p-value
``propagation``   input_uncertainty_check: prior predictive of assumed input uncertainty
``sbc``           linear_surrogate and sbc_check: simulation-based calibration
``throughput``    evals_per_second: likelihood evaluations per second
``measurements``  the readings CSV and DIN 5032-7 meter classes
``stage``         stage_parameters: the parameters a stage declares
``run``           run_calibration: ``luxsim calibrate`` end to end, with its report

The stage's uncertainty attributes are read from USD by :mod:`luxsim.usd.calibration_attrs`
(nothing here reads USD itself); the reports are written by :mod:`luxsim.report`.
"""
