"""The air the aircraft flies in (issue 14; the paper's Sec. VI future work).

* :mod:`urbannav.wind.steady`: steady wind at a reference height, log-law shear;
* :mod:`urbannav.wind.dryden`: MIL-F-8785C low-altitude Dryden gusts, exact discretisation;
* :mod:`urbannav.wind.urban`: reduced-order street-canyon channelling and exposure;
* :mod:`urbannav.wind.field`: the per-step air of the closed loop and the filter's augmented
  process model (``[filter] wind = "estimate"``);
* :mod:`urbannav.wind.ground`: ground-relative speed measurements (GPS speed, optical flow).
"""
