"""The GNSS-defences study file (``studies/gnss_defences.toml``, issue 33): it loads and every
point validates through ``urbannav sweep --check`` (no closed loop), its defence rows switch on
one defence each with shadow matching in loose coupling only, and the combination the rows
avoid (shadow matching with tight coupling) is refused, exit 2, naming the field."""

import tomllib
from pathlib import Path

import pytest

from urbannav.cli.main import main

STUDIES = Path(__file__).resolve().parents[2] / "studies"
STUDY = STUDIES / "gnss_defences.toml"
OFF = {"sensors.gnss.gate_sigma": 1.0e6, "sensors.gnss.raim": False,
       "sensors.gnss.nlos_mitigation": "none", "sensors.gnss.shadow_matching": False}  # fmt: skip


def _check(argv, capsys):
    try:
        main(argv)
    except SystemExit as ex:
        return ex.code or 0, capsys.readouterr().err
    return 0, capsys.readouterr().err


def test_every_point_validates(capsys):
    code, err = _check(["sweep", str(STUDY), "--check"], capsys)
    assert code == 0, err
    assert "88 points (route 2 x defence 11 x filter 4)" in err, err


def test_each_row_is_one_defence_and_shadow_matching_only_loose():
    spec = tomllib.loads(STUDY.read_text())
    assert spec["share_suites"] is True
    axes = {a["name"]: a for a in spec["axes"]}
    d = axes["defence"]
    assert len(d["values"]) == len(d["labels"]) == 11
    for row, label in zip(d["values"], d["labels"], strict=True):
        cfg = dict(zip(d["paths"], row, strict=True))
        on = [p for p, off in OFF.items() if cfg[p] != off]
        assert len(on) == (0 if label.endswith("none") else 1), (label, on)
        assert label.startswith(cfg["sensors.gnss.coupling"])
        if cfg["sensors.gnss.shadow_matching"]:
            assert cfg["sensors.gnss.coupling"] == "loose"
    # every base sets every defence key at its "off" value: one program for all rows
    for base in axes["route"]["values"]:
        gnss = tomllib.loads((STUDIES / base).read_text())["sensors"]["gnss"]
        assert gnss["nlos"] == "reflect"
        for p, off in OFF.items():
            assert gnss[p.split(".")[-1]] == off, (base, p)
    f = axes["filter"]
    rows = {lab: dict(zip(f["paths"], r, strict=True)) for lab, r in zip(f["labels"], f["values"],
            strict=True)}  # fmt: skip
    assert rows["INS"]["sensors.imu6.enabled"] and not rows["INS"]["sensors.ahrs.enabled"]
    assert not any(r["sensors.imu6.enabled"] for k, r in rows.items() if k != "INS")


@pytest.mark.parametrize("coupling, code", [("tight", 2), ("loose", 0)])
def test_shadow_matching_with_tight_coupling_is_refused(tmp_path, capsys, coupling, code):
    """What the combined (coupling, defence) axis avoids: a plain product would give shadow
    matching with tight coupling, which the receiver refuses."""
    p = tmp_path / "s.toml"
    p.write_text(
        f'name = "x"\nbase = "{STUDIES / "gnss_defences_transitions_base.toml"}"\nruns = 2\n'
        '[[axes]]\nname = "d"\npaths = ["sensors.gnss.coupling", "sensors.gnss.shadow_matching"]\n'
        f'values = [["{coupling}", true]]\n'
    )
    got, err = _check(["sweep", str(p), "--check"], capsys)
    assert got == code, err
    if code:
        assert "sensors.gnss.shadow_matching" in err and len(err.strip().splitlines()) == 1, err
