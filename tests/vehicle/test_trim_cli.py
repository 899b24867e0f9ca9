"""``urbannav trim``: JSON content (Table 8 trim) and bad input."""

import json

import typer
from typer.testing import CliRunner

from urbannav.cli import trim_cmd
from urbannav.cli.main import main
from urbannav.states import FEEDBACK_STATES, INPUT_NAMES, STATE_NAMES


def _main(argv):
    try:
        main(argv)
    except SystemExit as ex:
        return ex.code or 0
    return 0


def test_trim_json_table8(capsys):
    assert _main(["trim", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert abs(rep["state"]["alpha"] - 0.0893) < 0.002
    assert abs(rep["state"]["theta"] - 0.0893) < 0.002
    assert rep["state"]["V_T"] == 30.0
    assert list(rep["state"]) == list(STATE_NAMES)
    assert list(rep["input"]) == list(INPUT_NAMES)
    assert rep["feedback_states"] == list(FEEDBACK_STATES)
    K = rep["lqr_gain"]
    assert len(K) == 4 and all(len(row) == 11 for row in K)
    ev = rep["closed_loop_eigenvalues"]
    assert len(ev) == 11 and all(len(e) == 2 and e[0] < 0 for e in ev)


def test_trim_tables_and_climb():
    app = typer.Typer()
    trim_cmd.register(app)
    app.command("noop")(lambda: None)  # keep "trim" a sub-command
    res = CliRunner().invoke(app, ["trim", "--airspeed-mps", "32", "--gamma-deg", "5"])
    assert res.exit_code == 0, res.output
    assert "delta_e" in res.output and "closed-loop" in res.output and "alpha" in res.output


def test_trim_below_stall_exits_2(capsys):
    assert _main(["trim", "--airspeed-mps", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "stall" in err and "\n" not in err
