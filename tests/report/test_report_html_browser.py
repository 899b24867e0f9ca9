"""report.html in a real headless browser (Debian's Chromium driven by Playwright): the page
loads without console errors, every figure of the folder is embedded and decodes, nothing is
fetched from the network, and a screenshot is taken. Skips, with the reason, where the browser
or Playwright is not installed (CI's .ci/run installs both)."""

import base64
import re
import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _browser_or_skip():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Python playwright is not installed (pip install playwright)")
    if not Path(CHROMIUM).exists():
        pytest.skip("Chromium is not installed (apt-get install -y chromium)")
    return sync_playwright


def test_report_html_is_self_contained(tiny_reproduction):
    text = (tiny_reproduction / "report.html").read_text()
    pngs = sorted(p.name for p in tiny_reproduction.glob("*.png"))
    assert pngs  # the tiny scale draws figures too
    srcs = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,([^"]+)"', text)
    assert sorted(a for a, _ in srcs) == pngs
    for name, data in srcs:  # the embedded bytes are the files'
        assert base64.b64decode(data) == (tiny_reproduction / name).read_bytes()
    assert "http://" not in text and "https://" not in text and "<script" not in text
    for item in ("git revision", "JAX version", "JAX backend", "seed", "scale", "time total_s"):
        assert f"<td>{item}</td>" in text, item
    assert "x_N ratio" in text and "not reproduced" in text


def test_report_html_renders_in_headless_chromium(tiny_reproduction, tmp_path):
    sync_playwright = _browser_or_skip()
    n_png = len(list(tiny_reproduction.glob("*.png")))
    shot = tmp_path / "report.png"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            page = browser.new_page()
            errors, requests = [], []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on(
                "request",
                lambda r: (
                    requests.append(r.url) if not r.url.startswith(("file:", "data:")) else None
                ),
            )
            page.goto((tiny_reproduction / "report.html").as_uri(), wait_until="load")
            imgs = page.evaluate(
                "Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])"
            )
            page.screenshot(path=str(shot), full_page=True)
            title = page.title()
        finally:
            browser.close()
    assert errors == [] and requests == []
    assert len(imgs) == n_png
    assert all(done and width > 0 for _, done, width in imgs), imgs
    assert "tiny scale" in title
    assert shot.stat().st_size > 10_000 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
