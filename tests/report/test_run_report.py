"""``urbannav report DIR``: the page of a small run (realistic route, 2 runs, 2 s) and of a tiny
study (2 points), each made once for the module; the page renders in headless Chromium
without console errors and without loading anything, holds every applicable section, the
map's values are the RMS over the runs computed here from the stored truth and estimate, and
a bad folder exits 2 with one line leaving an existing output untouched."""

import html
import importlib.util
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import urbannav
from urbannav.cli.main import main
from urbannav.results.metrics import estimation_error, rms_over_runs

ROOT = Path(__file__).resolve().parents[2]
ROUTE = ROOT / "scenarios" / "examples" / "realistic_route.toml"
RUN_SECTIONS = ("summary", "map", "side-view", "errors", "nees", "sensors", "scenario",
                "provenance")  # fmt: skip
STUDY_SECTIONS = ("study-axes", "study-table", "study-plots", "points", "point-0", "point-1",
                  "scenario", "provenance")  # fmt: skip


def _testkit():
    spec = importlib.util.spec_from_file_location(
        "sweeps_testkit_for_report", ROOT / "tests" / "sweeps" / "sweeps_testkit.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _cli(args, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as ex:
        main(args)
    cap = capsys.readouterr()
    return ex.value.code, cap.out, cap.err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "route"
    urbannav.run(ROUTE, runs=2, overrides={"montecarlo.duration_s": 2.0}, out_dir=out)
    return out


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("study")
    src = base / "tiny.toml"
    src.write_text(_testkit().study_text(runs=2, chunk=2))
    out = base / "tiny"
    urbannav.sweep(src, out_dir=out)
    return out


@pytest.fixture(scope="module")
def run_page(run_dir) -> Path:
    with pytest.raises(SystemExit) as ex:
        main(["report", str(run_dir)])
    assert ex.value.code == 0
    return run_dir / "report.html"


@pytest.fixture(scope="module")
def interactive_page(run_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("interactive") / "route.html"
    with pytest.raises(SystemExit) as ex:
        main(["report", str(run_dir), "-o", str(out), "--interactive"])
    assert ex.value.code == 0
    return out


@pytest.fixture(scope="module")
def study_page(study_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("study_page") / "study.html"
    with pytest.raises(SystemExit) as ex:
        main(["report", str(study_dir), "-o", str(out)])
    assert ex.value.code == 0
    return out


def _ids(text: str) -> set[str]:
    return set(re.findall(r'<(?:section|div) id="([^"]+)"', text))


def test_run_page_has_every_section_and_no_absent_one(run_page):
    text = run_page.read_text()
    assert set(RUN_SECTIONS) <= _ids(text)
    # this scenario has neither GNSS from geometry nor wind: those sections are absent
    assert not {"gnss", "sky", "wind"} & _ids(text)
    assert "http://" not in text and "https://" not in text
    for item in ("urbannav_version", "git_revision", "jax_version", "seed", "runs"):
        assert f"<td>{item}</td>" in text, item
    assert html.escape('name = "realistic-route"') in text  # the scenario text


def test_map_values_are_the_rms_over_runs_of_the_stored_errors(run_page, run_dir):
    text = run_page.read_text()
    m = re.search(r'<script type="application/json" id="map-data">(.*?)</script>', text, re.S)
    data = json.loads(m.group(1))
    ds = urbannav.read_result(run_dir)
    truth = ds["truth"].values.astype(float)
    est = ds["estimate"].values.astype(float)
    # from first principles: sqrt(mean over runs of e_N^2 + e_E^2)
    e_n = est[..., 0] - truth[..., 0]
    e_e = est[..., 1] - truth[..., 1]
    expect = np.sqrt(np.mean(e_n**2 + e_e**2, axis=0))
    rms = rms_over_runs(estimation_error(truth, est))
    np.testing.assert_allclose(data["rms_horizontal_m"], expect, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(data["rms_horizontal_m"], np.hypot(rms[:, 0], rms[:, 1]),
                               rtol=1e-5, atol=1e-9)  # fmt: skip
    std = ds["std"].values.astype(float)
    sig3 = 3 * np.sqrt(np.mean(std[..., 0] ** 2 + std[..., 1] ** 2, axis=0))
    np.testing.assert_allclose(data["sigma3_horizontal_m"], sig3, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(data["time_s"], ds["time"].values)
    np.testing.assert_allclose(data["x_N_m"], truth[..., 0].mean(0), rtol=1e-6, atol=1e-6)
    assert len(data["rms_horizontal_m"]) == ds.sizes["time"] and expect.max() > 0


def test_study_page_sections_and_table(study_page, study_dir):
    text = study_page.read_text()
    assert set(STUDY_SECTIONS) <= _ids(text)
    ds = urbannav.sweeps.open_result(study_dir)
    truth = ds["truth"].values.astype(float)  # (q, lte, run, time, state)
    est = ds["estimate"].values.astype(float)
    for i in range(ds.sizes["q"]):
        e = est[i, 0, :, -1, :2] - truth[i, 0, :, -1, :2]
        final_h = math.sqrt(np.mean(np.sum(e**2, axis=-1)))
        assert f'<td class="num">{final_h:.3g}</td>' in text
    n_img = len(re.findall(r'<img alt="[^"]+" src="data:image/png;base64,', text))
    assert n_img >= 4  # two metrics against the q axis, two point figures
    assert "http://" not in text and "https://" not in text


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip


#: (bokeh documents, canvases drawn, also inside shadow roots); (-1, 0) without bokeh
COUNT_BOKEH = """(() => {
  const c = r => { let n = r.querySelectorAll('canvas').length;
    for (const e of r.querySelectorAll('*')) if (e.shadowRoot) n += c(e.shadowRoot);
    return n; };
  return [typeof Bokeh === 'undefined' ? -1 : Bokeh.documents.length, c(document)];
})()"""


def _render(page: Path, shot: Path):
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Python playwright is not installed (pip install playwright)")
    if not Path(CHROMIUM).exists():
        pytest.skip("Chromium is not installed (apt-get install -y chromium)")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            pg = browser.new_page(viewport={"width": 1200, "height": 900})
            errors, requests = [], []
            pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            pg.on("pageerror", lambda e: errors.append(str(e)))
            pg.on(
                "request",
                lambda r: (
                    requests.append(r.url) if not r.url.startswith(("file:", "data:")) else None
                ),
            )
            pg.goto(page.as_uri(), wait_until="load")
            imgs = pg.evaluate(
                "Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])"
            )
            map_json = pg.evaluate("JSON.parse(document.getElementById('map-data')?.textContent"
                                   " ?? 'null')")  # fmt: skip
            pg.wait_for_timeout(500)
            n_bokeh = pg.evaluate(COUNT_BOKEH)
            pg.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    return errors, requests, imgs, map_json, n_bokeh


@pytest.mark.parametrize("which", ["run", "study", "interactive"])
def test_page_renders_in_headless_chromium(which, request, tmp_path):
    page = request.getfixturevalue(f"{which}_page")
    shot = tmp_path / "shot.png"
    errors, requests, imgs, map_json, n_bokeh = _render(page, shot)
    assert errors == [] and requests == []
    assert imgs and all(done and width > 0 for _, done, width in imgs), imgs
    if which != "study":
        assert len(imgs) == 5  # map, side view, errors, NEES, sensors
        assert map_json is not None and len(map_json["rms_horizontal_m"]) == 21
    if which == "interactive":  # bokeh drew its figures from the inline JavaScript
        assert n_bokeh[0] == 1 and n_bokeh[1] >= 2, n_bokeh
    else:  # the static pages run no script
        assert n_bokeh == [-1, 0]
    assert shot.stat().st_size > 10_000 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _zattrs(folder: Path) -> Path:
    return folder / "result.zarr" / ".zattrs"


def _spoil(kind: str, src: Path, dst: Path) -> Path:
    if kind == "missing":
        return dst
    if kind == "empty":
        dst.mkdir()
        return dst
    shutil.copytree(src, dst)
    if kind == "no-manifest":
        (dst / "manifest.json").unlink()
    elif kind == "no-zarr":
        shutil.rmtree(dst / "result.zarr")
    elif kind == "bad-manifest":
        (dst / "manifest.json").write_text("{ not json")
    elif kind == "corrupt-zarr":
        _zattrs(dst).write_text("\x00\x01 garbage")
    elif kind == "incomplete":
        man = json.loads((dst / "manifest.json").read_text())
        man["complete"] = False
        (dst / "manifest.json").write_text(json.dumps(man))
    elif kind == "other-version":
        a = json.loads(_zattrs(dst).read_text())
        a["urbannav_version"] = "9.3.0"
        _zattrs(dst).write_text(json.dumps(a))
    return dst


@pytest.mark.parametrize("kind", ["missing", "empty", "no-manifest", "no-zarr", "bad-manifest",
                                  "corrupt-zarr", "incomplete", "other-version"])  # fmt: skip
def test_bad_folder_exits_2_with_one_line_and_keeps_the_output(kind, run_dir, tmp_path, capsys):
    bad = _spoil(kind, run_dir, tmp_path / "bad")
    out = tmp_path / "keep.html"
    out.write_text("KEEP")
    code, _, err = _cli(["report", str(bad), "-o", str(out)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert out.read_text() == "KEEP"
    left = sorted(p.name for p in tmp_path.iterdir())  # no temporary file left behind
    assert left == (["keep.html"] if kind == "missing" else ["bad", "keep.html"])
    if kind == "other-version":
        assert "9.3.0" in lines[0]


GNSS = ROOT / "scenarios" / "examples" / "gnss_canyon.toml"


@pytest.fixture(scope="module")
def gnss_wind_page(tmp_path_factory) -> Path:
    """GNSS from the city's geometry and an estimated steady wind (both optional sections), 2 runs
    of 1 s: one more compiled closed loop."""
    out = tmp_path_factory.mktemp("gnss_wind") / "gnss"
    over = {"montecarlo.duration_s": 1.0, "wind.speed_mps": 5.0, "wind.from_deg": 90.0,
            "filter.wind": "estimate"}  # fmt: skip
    urbannav.run(GNSS, runs=2, overrides=over, out_dir=out)
    with pytest.raises(SystemExit) as ex:
        main(["report", str(out)])
    assert ex.value.code == 0
    return out / "report.html"


def test_gnss_and_wind_sections_where_the_result_has_them(gnss_wind_page, tmp_path):
    text = gnss_wind_page.read_text()
    assert set(RUN_SECTIONS) | {"gnss", "sky", "wind"} <= _ids(text)
    errors, requests, imgs, _, _ = _render(gnss_wind_page, tmp_path / "shot.png")
    assert errors == [] and requests == []
    assert len(imgs) >= 8 and all(done and width > 0 for _, done, width in imgs), imgs
