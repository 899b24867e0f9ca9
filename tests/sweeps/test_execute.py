"""Executing studies: the result equals single runs; in-process, a 2-worker local cluster, a
cluster that loses a worker mid-study and an interrupted-then-resumed study all give the same
arrays, with every run written exactly once."""

import json
import os
import signal
from collections import Counter

import numpy as np
import pytest

import urbannav
from urbannav.sweeps import load_study, local_cluster, open_result
from urbannav.sweeps.point import run_study
from urbannav.sweeps.store import task_log_entries

RUN_VARS = ("truth", "estimate", "std", "nees", "alt_class", "sl_class")


def _same(a, b, names=RUN_VARS + ("rms_error", "rms_final", "nees_mean")):
    for v in names:
        np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)


def _cli(main, argv):
    """Run the CLI in-process; success may return or exit 0."""
    try:
        main(argv)
    except SystemExit as ex:
        assert ex.code in (0, None), ex.code


def _once_each(out, n_tasks):
    keys = Counter((e["point"], e["start"]) for e in task_log_entries(out))
    assert len(keys) == n_tasks and set(keys.values()) == {1}, keys


def test_result_layout_and_points_equal_single_runs(tiny_reference, tiny_study, tmp_path):
    ds = tiny_reference
    assert list(ds["estimate"].dims) == ["q", "lte", "run", "time", "state"]
    assert ds.sizes["run"] == 6 and list(ds.lte.values) == ["paper"]
    assert list(ds["lte__sensors_lte_rate_hz"].values) == [0.25]
    assert not np.isnan(ds["estimate"].values).any()
    assert (ds["alt_class"].values >= 1).all()
    st = load_study(tiny_study)
    for pt in st.points:
        single = run_study(pt.scenario)  # the same scenario through `urbannav run`'s path
        sel = {a.name: i for a, i in zip(st.axes, pt.index, strict=True)}
        for v in ("truth", "estimate", "std", "nees"):
            np.testing.assert_array_equal(ds[v].isel(sel).values, single[v].values, err_msg=v)
        np.testing.assert_array_equal(ds["rms_final"].isel(sel).values, single["rms_final"].values)
    # a larger process noise leaves a larger filter sigma: the axis really reaches the filter
    assert float(ds["sigma_final"].sel(state="x_E")[1, 0]) > float(
        ds["sigma_final"].sel(state="x_E")[0, 0]
    )
    h = np.hypot(ds["rms_final"].sel(state="x_N"), ds["rms_final"].sel(state="x_E"))
    np.testing.assert_allclose(ds["rms_horizontal_final"].values, h.values)


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client

    cl = local_cluster(2)
    client = Client(cl)
    yield client
    client.close()
    cl.close()


def test_local_cluster_listens_on_loopback_and_equals_in_process(
    cluster, tiny_reference, tiny_study, tmp_path
):
    info = cluster.scheduler_info()
    assert cluster.scheduler.address.startswith("tcp://127.0.0.1:")
    assert len(info["workers"]) == 2
    assert all(a.startswith("tcp://127.0.0.1:") for a in info["workers"])
    assert "127.0.0.1" in cluster.dashboard_link
    out = tmp_path / "dask"
    ds = urbannav.sweep(tiny_study, out_dir=out, client=cluster)
    _same(ds, tiny_reference)
    _once_each(out, 6)
    workers = {e["worker"] for e in task_log_entries(out)}
    assert workers <= set(info["workers"])


def test_killed_worker_costs_a_retry_not_a_run(cluster, tiny_reference, tiny_study, tmp_path):
    out = tmp_path / "killed"
    killed = []

    def on_task(entry):
        if killed:
            return
        pids = cluster.run(os.getpid)
        busy = cluster.processing()
        # a worker that is processing a task right now (else any other worker)
        victims = [a for a, ks in busy.items() if ks] or [a for a in pids if a != entry["worker"]]
        os.kill(pids[victims[0]], signal.SIGKILL)
        killed.append(victims[0])

    ds = urbannav.sweep(tiny_study, out_dir=out, client=cluster, on_task=on_task)
    assert killed
    assert json.loads(ds.attrs["failed_tasks"]) == []
    _same(ds, tiny_reference)
    _once_each(out, 6)
    cluster.wait_for_workers(2, timeout=60)  # the nanny restarts the worker


def test_interrupted_study_resumes_to_the_same_result(tiny_reference, tiny_study, tmp_path):
    out = tmp_path / "resume"
    seen = []

    def stop_after_two(entry):
        seen.append(entry)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        urbannav.sweep(tiny_study, out_dir=out, on_task=stop_after_two)
    assert len(task_log_entries(out)) == 2
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] is False
    # without --resume the folder is not touched
    from urbannav.errors import InputError

    with pytest.raises(InputError, match="--resume"):
        urbannav.sweep(tiny_study, out_dir=out)
    ds = urbannav.sweep(tiny_study, out_dir=out, resume=True)
    _same(ds, tiny_reference)
    _once_each(out, 6)
    assert json.loads((out / "manifest.json").read_text())["complete"] is True


def test_resume_refuses_another_study(tiny_reference, tiny_study, tmp_path):
    from urbannav.errors import InputError

    out = tmp_path / "r2"
    urbannav.sweep(tiny_study, out_dir=out, runs=2)
    with pytest.raises(InputError, match="another study"):
        urbannav.sweep(tiny_study, out_dir=out, resume=True)


def test_a_failing_task_is_logged_and_the_others_finish(tiny_study, tmp_path, monkeypatch, capsys):
    from urbannav.cli.main import main
    from urbannav.sweeps import execute

    real = execute.compute_task

    def flaky(payload, cache=None):
        if "process_noise = 0.001" in payload["scenario_toml"] and payload["start"] == 2:
            raise RuntimeError("injected failure")
        return real(payload, cache)

    monkeypatch.setattr(execute, "compute_task", flaky)
    out = tmp_path / "fail"
    with pytest.raises(SystemExit) as ex:
        main(["sweep", str(tiny_study), "-o", str(out)])
    assert ex.value.code == 1
    err = capsys.readouterr().err
    assert "1 of 6 tasks failed" in err and "q=0.001" in err and "runs 2..3" in err
    log = (out / "errors.log").read_text()
    assert "q=0.001" in log and "RuntimeError: injected failure" in log and "Traceback" in log
    assert len(task_log_entries(out)) == 5
    ds = open_result(out)
    assert np.isnan(ds["estimate"].values[1, 0, 2:4]).all()
    assert not np.isnan(ds["estimate"].values[1, 0, [0, 1, 4, 5]]).any()
    # resume reruns only the failed task
    monkeypatch.setattr(execute, "compute_task", real)
    _cli(main, ["sweep", str(tiny_study), "-o", str(out), "--resume"])
    assert len(task_log_entries(out)) == 6


def test_plot_lines_and_heatmap(tmp_path, capsys):
    from sweeps_testkit import study_text

    from urbannav.cli.main import main

    out = tmp_path / "study"
    src = tmp_path / "tiny.toml"
    src.write_text(study_text(runs=2))
    urbannav.sweep(src, out_dir=out)
    png = tmp_path / "lines.png"
    _cli(main, ["plot", str(out), "--x", "q", "-o", str(png)])
    assert png.stat().st_size > 1000
    hm = tmp_path / "heat.png"
    _cli(
        main,
        [
            "plot",
            str(out),
            "--x",
            "q",
            "--heatmap",
            "lte",
            "--metric",
            "rms_final",
            "--state",
            "x_N",
            "-o",
            str(hm),
        ],
    )
    assert hm.stat().st_size > 1000
    for bad, needle in (
        (["--x", "speed"], "no such study axis"),
        (["--x", "q", "--metric", "colour"], "unknown metric"),
        (["--x", "q", "--sel", "lte=fast"], "no such value"),
    ):
        with pytest.raises(SystemExit) as ex:
            main(["plot", str(out), *bad])
        assert ex.value.code == 2
        assert needle in capsys.readouterr().err


def test_cli_on_an_existing_scheduler(cluster, tiny_reference, tiny_study, tmp_path, capsys):
    from urbannav.cli.main import main

    out = tmp_path / "cli"
    _cli(main, ["sweep", str(tiny_study), "-o", str(out), "--scheduler", cluster.scheduler.address])
    err = capsys.readouterr().err
    assert "dashboard http://127.0.0.1:" in err
    _same(open_result(out), tiny_reference)
    # an existing folder is never replaced without --overwrite
    with pytest.raises(SystemExit) as ex:
        main(["sweep", str(tiny_study), "-o", str(out)])
    assert ex.value.code == 2 and "--overwrite" in capsys.readouterr().err


def test_unreachable_scheduler_exits_2(tiny_study, tmp_path, capsys):
    from urbannav.cli.main import main

    with pytest.raises(SystemExit) as ex:
        main(
            [
                "sweep",
                str(tiny_study),
                "-o",
                str(tmp_path / "x"),
                "--scheduler",
                "tcp://127.0.0.1:9",
            ]
        )
    err = capsys.readouterr().err
    assert ex.value.code == 2 and "--scheduler" in err
    assert len(err.strip().splitlines()[-1:]) == 1
