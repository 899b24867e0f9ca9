"""Tables and figures of the transitions study (``studies/transitions.toml``) for docs/.

    python studies/transitions_answer.py results/transitions [--figures docs/figures]
        [--baseline results/transitions_table_gps]   # studies/transitions_table_gps.toml

Prints, per path, GPS model and filter: the final (t = 20 s) horizontal RMS error (over the
runs) with its Monte Carlo standard error, the fraction of the flight with a fix, the mean
NEES (12 states), and the horizontal RMS error and 3-sigma 1 s after each ALT/SL class
transition of the path; the study's elapsed time against the table-only study. Draws, per
path, the horizontal RMS error and the filter's 3-sigma against time for every GPS model and
filter with the ALT/SL class shaded along the time axis, and the received satellites / HDOP.

"Time with a fix": table GPS, the fraction of recorded steps whose true ALT class the
availability table ("alt12") allows; geometry, the mean of ``gnss_fix`` (the measurement the
receiver would give is valid: >= 4 satellites loose, >= 2 tight).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from urbannav.sweeps import open_result

CLASS_COLOURS = {
    (1, 1): "#ffffff", (1, 2): "#ffffff", (1, 3): "#ffffff",
    (2, 1): "#d9e8f5", (2, 2): "#f5e3c8", (2, 3): "#dcefd9",
    (3, 1): "#9ec3e6", (3, 2): "#f0c58a", (3, 3): "#a8d8a0",
}  # fmt: skip


def horizontal_sq(ds, sel):
    pt = ds.sel(sel)
    e = pt["truth"].values - pt["estimate"].values  # (run, time, state)
    return e[..., 0] ** 2 + e[..., 1] ** 2  # (run, time)


def horizontal_sigma(ds, sel):
    s = ds.sel(sel)["std"].values
    return np.sqrt(np.mean(s[..., 0] ** 2 + s[..., 1] ** 2, axis=0))  # (time,)


def fix_fraction(ds, sel, label):
    pt = ds.sel(sel)
    if str(label).startswith("table"):
        return float(np.mean(pt["alt_class"].values <= 2))  # availability "alt12"
    return float(np.nanmean(pt["gnss_fix"].values))


def transitions(ds, sel):
    """Recorded times where the (ALT, SL) class of run 0's true position changes."""
    pt = ds.sel(sel).isel(run=0)
    a, s = pt["alt_class"].values, pt["sl_class"].values
    t = ds.time.values
    out = []
    for i in range(1, t.size):
        if (a[i], s[i]) != (a[i - 1], s[i - 1]):
            out.append((i, float(t[i]), (int(a[i - 1]), int(s[i - 1])), (int(a[i]), int(s[i]))))
    return out


def shade(ax, ds, sel):
    pt = ds.sel(sel).isel(run=0)
    a, s, t = pt["alt_class"].values, pt["sl_class"].values, ds.time.values
    start = 0
    for i in range(1, t.size + 1):
        if i == t.size or (a[i], s[i]) != (a[start], s[start]):
            ax.axvspan(t[start], t[min(i, t.size - 1)], color=CLASS_COLOURS[(int(a[start]),
                       int(s[start]))], lw=0, zorder=0)  # fmt: skip
            start = i


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("result")
    ap.add_argument("--figures", default=None)
    ap.add_argument("--baseline", default=None, help="the same study with table GPS only")
    a = ap.parse_args()
    ds = open_result(a.result)
    runs = ds.sizes["run"]
    dt_rec = float(ds.time.values[1] - ds.time.values[0])
    lag = int(round(1.0 / dt_rec))
    print(f"{runs} runs per point; recording every {dt_rec:g} s\n")
    for path in ds["path"].values:
        print(f"## path: {path}")
        f0 = ds["filter"].values[0]
        tr = transitions(ds, {"path": path, "gps": ds["gps"].values[0], "filter": f0})
        desc = ", ".join(f"{t:.1f} s {c0}->{c1}" for _, t, c0, c1 in tr)
        print(f"class transitions (ALT, SL) of the true path: {desc}\n")
        print("| GPS | filter | final horizontal RMS (m) +- se | time with a fix | NEES | "
              "RMS / 3-sigma 1 s after each transition (m) |")  # fmt: skip
        print("|---|---|---|---|---|---|")
        for gps in ds["gps"].values:
            for filt in ds["filter"].values:
                sel = {"path": path, "gps": gps, "filter": filt}
                sq = horizontal_sq(ds, sel)
                fin = sq[:, -1]
                rms = np.sqrt(fin.mean())
                se = fin.std(ddof=1) / (2 * rms * np.sqrt(runs)) if runs > 1 else np.nan
                sig = horizontal_sigma(ds, sel)
                nees = float(ds["nees_time_mean"].sel(sel))
                after = []
                for i, _, _, _ in tr:
                    j = min(i + lag, sq.shape[1] - 1)
                    after.append(f"{np.sqrt(sq[:, j].mean()):.1f}/{3 * sig[j]:.1f}")
                print(f"| {gps} | {filt} | {rms:.2f} +- {se:.2f} | "
                      f"{100 * fix_fraction(ds, sel, gps):.0f} % | {nees:.1f} | "
                      f"{' '.join(after)} |")  # fmt: skip
        for g in ds["gps"].values:
            if str(g).startswith("table"):
                continue
            pt = ds.sel({"path": path, "gps": g, "filter": f0})
            n = pt["gnss_sats_received"].values
            nl = pt["gnss_sats_nlos"].values
            h = pt["gnss_hdop"].values
            print(f"{g}: received satellites median {np.median(n):.0f}, min {n.min():.0f}, "
                  f"NLOS median {np.median(nl):.0f} max {nl.max():.0f}; HDOP median "
                  f"{np.nanmedian(h):.2f}, max {np.nanmax(h):.2f}")  # fmt: skip
        print()
    man = json.loads((Path(a.result) / "manifest.json").read_text())
    el = float(ds.attrs.get("elapsed_s", man.get("elapsed_s", np.nan)))
    print(f"study elapsed: {el:.0f} s")
    timings(Path(a.result))
    if a.baseline:
        b = open_result(a.baseline)
        bman = json.loads((Path(a.baseline) / "manifest.json").read_text())
        eb = float(b.attrs.get("elapsed_s", bman.get("elapsed_s", np.nan)))
        print(f"table-only study elapsed: {eb:.0f} s; ratio {el / eb:.2f}")
    if a.figures:
        figures(ds, Path(a.figures))


def timings(result: Path) -> None:
    """Per task (point x runs) wall time from the study's task log: the first task of a
    structure compiles its program, later points of the same structure (the second path)
    reuse it, so their time is the execution alone."""
    rows = [json.loads(x) for x in (result / "tasks.jsonl").read_text().splitlines() if x]
    print("| path | GPS | filter | task wall time (s) |")
    print("|---|---|---|---|")
    for r in rows:
        lab = r["labels"]
        print(f"| {lab['path']} | {lab['gps']} | {lab['filter']} | {r['elapsed_s']:.1f} |")


def figures(ds, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    colours = ["k", "tab:blue", "tab:red", "tab:green", "tab:purple"]
    t = ds.time.values
    for path in ds["path"].values:
        filts = list(ds["filter"].values)
        fig, axes = plt.subplots(len(filts) + 1, 1, figsize=(9, 2.6 * (len(filts) + 1)),
                                 sharex=True)  # fmt: skip
        for ax, filt in zip(axes, filts, strict=False):
            shade(ax, ds, {"path": path, "gps": ds["gps"].values[0], "filter": filt})
            for c, gps in zip(colours, ds["gps"].values, strict=False):
                sel = {"path": path, "gps": gps, "filter": filt}
                ax.plot(t, np.sqrt(horizontal_sq(ds, sel).mean(0)), color=c, lw=1.2,
                        label=f"{gps} RMS")  # fmt: skip
                ax.plot(t, 3 * horizontal_sigma(ds, sel), color=c, lw=0.8, ls="--")
            ax.set_ylabel("horizontal (m)")
            ax.set_yscale("log")
            ax.set_title(f"{path}, {filt}: RMS error (solid), filter 3-sigma (dashed)",
                         fontsize=9)  # fmt: skip
        axes[0].legend(fontsize=7, ncol=2)
        ax = axes[-1]
        shade(ax, ds, {"path": path, "gps": ds["gps"].values[0], "filter": filts[0]})
        ax2 = ax.twinx()
        for g in ds["gps"].values:
            if str(g).startswith("table") or "tight" in str(g):
                continue
            pt = ds.sel({"path": path, "gps": g, "filter": filts[0]})
            c = "tab:red" if "reflect" in str(g) else "k"
            ax.plot(t, pt["gnss_sats_received"].values.mean(0), c, label=f"received, {g}")
            if "reflect" in str(g):
                ax.plot(t, pt["gnss_sats_nlos"].values.mean(0), c, ls=":", label="of them NLOS")
            else:
                ax2.plot(t, pt["gnss_hdop"].values.mean(0), "tab:blue", lw=0.8)
                ax2.set_ylabel("HDOP (line of sight only)", color="tab:blue")
        ax.legend(fontsize=7, loc="upper left")
        ax.set_ylabel("GPS satellites")
        ax.set_xlabel("time (s); shading: ALT/SL class (white ALT-1; blue canyon, orange "
                      "intersection, green one-sided; darker ALT-3)")  # fmt: skip
        fig.tight_layout()
        name = "transitions_" + str(path).split()[0] + ".png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        print(f"wrote {out / name}")


if __name__ == "__main__":
    main()
