"""Strapdown inertial navigation building blocks (issue 32; MODELS.md section 8).

Self-contained, pure-JAX pieces that the sensor and estimator layers call:

* :mod:`urbannav.ins.imu_catalogue` -- IMU parts and grades (``imu_parts.toml``) and the
  validated :class:`~urbannav.ins.imu_catalogue.ImuSpec` (SI units);
* :mod:`urbannav.ins.imu_errors` -- the IMU error process of the truth side (turn-on bias,
  scale factor, misalignment, white noise, Gauss-Markov bias instability, random walk);
* :mod:`urbannav.ins.mechanisation` -- strapdown mechanisation in local NED (flat Earth);
* :mod:`urbannav.ins.error_state` -- the 15-state error-state model (F, G, Phi, Qd, injection
  and reset);
* :mod:`urbannav.ins.filter` -- the error-state EKF on the mechanisation (init, predict,
  Joseph-form update with injection and reset, GNSS position / velocity measurement rows).

Layer: below ``vehicle`` and ``filters`` (both may import it); imports only ``errors`` and
``precision``-floor modules. The truth's specific force is :mod:`urbannav.vehicle.specific_force`.
"""
