"""Lab calibration and stochastic modelling of inertial sensors (Park & Gao 2008, sections 2, 4, 5).

One module per job:

* :mod:`calibration.prepare` - checks (too short, NaN, constant, units, trends), warm-up
  cut, averaging to the bias time scale, detrending;
* :mod:`calibration.ar` - Burg, Yule-Walker and forward-backward least-squares AR
  estimates of every order, FPE/AIC/MDL and the residual-variance plateau rule,
  stability; the paper's sign ``X_t + a_1 X_(t-1) + ... = e_t``;
* :mod:`calibration.correlation` - autocorrelation (FFT), PSD, Gauss-Markov fit;
* :mod:`calibration.allan` - overlapping Allan deviation of rate data, IEEE 952 terms
  (bias instability B = floor / 0.664), GM mapping;
* :mod:`calibration.stochastic` - the one-call API: ``fit_ar``, ``fit_gauss_markov``,
  ``allan_deviation``, ``fit_allan_terms``, ``model_series``, ``average_models``
  (what the simulator's self-checks call);
* :mod:`calibration.accel`, :mod:`calibration.gyro`, :mod:`calibration.runs` -
  multi-position / rotating-table and stepped rate-table least squares, Tables 2-3;
* :mod:`calibration.compass`, :mod:`calibration.declination` - hard/soft iron from a
  360-degree turn, declination from config or the WMM;
* :mod:`calibration.model_file` - results into the sensor-model TOML fusion loads;
* :mod:`calibration.inputs`, :mod:`calibration.report`, :mod:`calibration.progress` -
  CSV/MCAP input, plots and summary, progress on stderr.

The workflow for a field engineer is docs/calibration.md.
"""
