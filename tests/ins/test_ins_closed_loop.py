"""The INS in the closed loop (issue 32): ``filter.kind = "ins"`` with an ``inertial`` sensor
through the engine (``urbannav.sweeps.point.run_study``, the code path of ``urbannav run``).

* consistency: 50 runs of 20 s in open space with a tactical IMU (Honeywell HG4930), the table
  GPS at 1 Hz and air data: the run-mean NEES over the paper's 12 states (the INS's ``mean_cov``)
  lies in its two-sided 95 % band (chi-square of 50 x 12 degrees of freedom, / 50) at >= 90 % of
  the recorded times;
* bias estimation (the same flight, the part without scale-factor and misalignment errors):
  at the end the INS's bias estimates (``aux_estimate``) lie within 3 sigma (``aux_std``) of
  the IMU's true total biases (``sensor_truth``, the sensor's own error process) for >= 95 % of
  runs and axes (a consistent filter: 99.7 %);
* the model-based EKF on the same scenario ignores the IMU (a process input): its result
  equals the scenario without the IMU bit for bit;
* bad input: exit 2 with one line naming the field, nothing written.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from urbannav.cli.main import main
from urbannav.config import load_scenario
from urbannav.sweeps.point import run_study

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "scenarios" / "examples" / "ins_canyon.toml"
RUNS = 50
OPEN = [
    "city.generator=open",
    "city.params={}",
    "guidance.alt_m=100.0",
    "sensors.imu6.part=hg4930",
    "montecarlo.duration_s=20.0",
    f"montecarlo.runs={RUNS}",
    "output.record_every_steps=50",
]


@pytest.fixture(scope="module")
def open_flight(runners):
    return run_study(load_scenario(EXAMPLE, OPEN), cache=runners)


def test_nees_in_its_band_for_90_percent_of_the_flight(open_flight):
    ds = open_flight
    nees = ds["nees"].values.mean(axis=0)  # (time,) run mean
    lo, hi = (chi2.ppf(q, RUNS * 12) / RUNS for q in (0.025, 0.975))
    inside = np.mean((nees > lo) & (nees < hi))
    assert inside >= 0.9, (inside, lo, hi, nees.min(), nees.mean(), nees.max())


#: the part without scale-factor and misalignment errors: the 15 states hold biases only, and
#: in level flight a scale factor or misalignment acting on gravity is a bias the filter absorbs
#: but the IMU's recorded (turn-on + in-run) bias does not contain
NO_SCALE = (
    "sensors.imu6.imu={gyro_scale_factor_ppm = 0.0, gyro_misalignment_mrad = 0.0, "
    "accel_scale_factor_ppm = 0.0, accel_misalignment_mrad = 0.0}"
)


@pytest.fixture(scope="module")
def open_flight_biases_only(runners):
    return run_study(load_scenario(EXAMPLE, [*OPEN, NO_SCALE]), cache=runners)


def test_bias_estimates_within_3_sigma_of_the_true_biases(open_flight_biases_only):
    ds = open_flight_biases_only
    assert list(ds.aux_state.values) == ["b_a_x", "b_a_y", "b_a_z", "b_g_x", "b_g_y", "b_g_z"]
    assert list(ds.sensor_state.values) == [f"imu6_{n}" for n in ds.aux_state.values]
    est = ds["aux_estimate"].values[:, -1]
    sd = ds["aux_std"].values[:, -1]
    truth = ds["sensor_truth"].values[:, -1]
    z = (truth - est) / sd
    within = np.mean(np.abs(z) < 3.0)
    assert within >= 0.95, (within, np.sqrt(np.mean(z**2, axis=0)))
    # the vertical accelerometer bias is observed in level flight (GPS and barometric height):
    # its sigma shrinks well below the prior's (measured 0.13); the others stay near their
    # priors in 20 s of straight flight (tilt and heading trade against them)
    ratio = sd.mean(0) / ds["aux_std"].values[:, 1].mean(0)
    assert ratio[2] < 0.5, ratio


def test_model_based_ekf_ignores_the_imu(runners):
    short = ["montecarlo.duration_s=2.0", "montecarlo.runs=2", "output.record_every_steps=50"]
    base = [*OPEN[:4], *short, "filter.kind=ekf", "sensors.ahrs.type=ahrs"]
    with_imu = run_study(load_scenario(EXAMPLE, base), cache=runners)
    without = run_study(
        load_scenario(EXAMPLE, [*base, "sensors.imu6.enabled=false"]), cache=runners
    )
    for v in ("truth", "estimate", "std", "nees"):
        np.testing.assert_array_equal(with_imu[v].values, without[v].values)


BAD = [
    ("sensors.imu6.part=nope", "sensors.imu6.part"),
    ("sensors.imu6.grade=military", "sensors.imu6.grade"),
    ("sensors.imu6.imu={gyro_noise_density_rps_rthz = -1.0}", "sensors.imu6.imu.gyro_noise"),
    ("sensors.imu6.imu={accel_bias_corr_time_s = 0.0}", "sensors.imu6.imu.accel_bias_corr"),
    ("sensors.imu6.imu={gyro_bias_instability_rps = nan}", "sensors.imu6.imu.gyro_bias_inst"),
    ("sensors.imu6.rate_hz=200.0", "sensors.imu6.rate_hz"),
    ("sensors.imu6.rate_hz=30.0", "sensors.imu6.rate_hz"),
    ("sensors.imu6.delay_s=0.01", "sensors.imu6.delay_s"),
    ("sensors.imu6.enabled=false", "filter.kind"),
    ("vehicle.dispersion.thrust=-0.1", "vehicle.dispersion"),
]


@pytest.mark.parametrize("setting,field", BAD, ids=[b[1] + ":" + b[0][-12:] for b in BAD])
def test_bad_input_exits_2_naming_the_field_and_writes_nothing(tmp_path, capsys, setting, field):
    out = tmp_path / "out"
    argv = ["run", str(EXAMPLE), "--runs", "2", "--set", "montecarlo.duration_s=1.0",
            "--set", setting, "-o", str(out)]  # fmt: skip
    with pytest.raises(SystemExit) as ex:
        main(argv)
    err = capsys.readouterr().err
    assert ex.value.code == 2, (ex.value.code, err[-500:])
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in err, err
    assert not out.exists()
