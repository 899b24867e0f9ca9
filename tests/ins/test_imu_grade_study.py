"""The IMU-grade study file (``studies/imu_grade.toml``, issue 32): every point validates
through ``urbannav sweep --check`` (no closed loop); the INS rows fly the IMU without the
AHRS and the body-rate IMU, the EKF rows with them; every point shares one duration (one
compiled program per estimator); the answer script's canyon geometry is the base's."""

import tomllib
from pathlib import Path

from urbannav.cli.main import main

STUDIES = Path(__file__).resolve().parents[2] / "studies"
STUDY = STUDIES / "imu_grade.toml"


def test_every_point_validates(capsys):
    try:
        main(["sweep", str(STUDY), "--check"])
        code = 0
    except SystemExit as ex:
        code = ex.code or 0
    err = capsys.readouterr().err
    assert code == 0, err
    assert "96 points (part 4 x outage 4 x estimator 2 x aiding 3)" in err, err


def test_estimator_rows_and_the_answer_scripts_geometry():
    spec = tomllib.loads(STUDY.read_text())
    base = tomllib.loads((STUDIES / spec["base"]).read_text())
    axes = {a["name"]: a for a in spec["axes"]}
    est = axes["estimator"]
    rows = {lab: dict(zip(est["paths"], v, strict=True)) for lab, v in zip(est["labels"], est["values"], strict=True)}  # fmt: skip
    assert rows["INS"] == {"filter.kind": "ins", "sensors.ahrs.enabled": False,
                           "sensors.imu.enabled": False}  # fmt: skip
    assert rows["model-based EKF"]["filter.kind"] == "ekf"
    assert rows["model-based EKF"]["sensors.ahrs.enabled"] is True
    assert spec["share_suites"] is True
    assert base["sensors"]["imu6"]["type"] == "inertial"
    # the longest canyon ends inside the fixed duration (studies/imu_grade_answer.py reads the
    # error where each run passes the canyon's end)
    import importlib.util

    sp = importlib.util.spec_from_file_location("answer", STUDIES / "imu_grade_answer.py")
    answer = importlib.util.module_from_spec(sp)
    sp.loader.exec_module(answer)
    start = base["city"]["params"]["start_n_m"]
    assert answer.CANYON_START_M == start
    longest = max(axes["outage"]["values"])
    x0 = 5.0  # Table 8's x_N
    t_exit = (start + longest - x0) / base["guidance"]["airspeed_mps"]
    assert t_exit < base["montecarlo"]["duration_s"], t_exit
