"""Tables and figures of the GNSS-defences study (``studies/gnss_defences.toml``) for docs/.

    python studies/gnss_defences_answer.py results/gnss_defences [--figures docs/figures]
        [--gates results/gnss_defences_gates]

Prints, per route, defence (with its coupling) and estimator:

* the final (t = end) horizontal RMS error over the runs with its Monte Carlo standard error
  (delta method, ``sd(e^2) / (2 RMS sqrt(N))``), the time-RMS for t >= 2 s, and the horizontal
  RMS 1 s after each ALT/SL class transition of run 0's true path (as
  ``studies/transitions_answer.py``), with their mean;
* the NEES (12 states): its mean over runs and time, and the fraction of recorded times whose
  run-mean lies in the two-sided 95 % band ``chi2(12 N) / N`` (``urbannav.results.metrics``);
  the same for the horizontal NEES ``e_N^2 / s_N^2 + e_E^2 / s_E^2`` from the recorded
  standard deviations (diagonal: the x_N, x_E correlation is not recorded; band ``chi2(2 N) /
  N``), the one that judges the GNSS (the INS's 12-state NEES is dominated by its attitude);
* what the receiver removed, summed over the recorded steps (each records the latest 1-Hz
  acquisition, so the sums weight every acquisition alike): 3DMA, NLOS removed
  ``sum gnss_mitigated_nlos / sum gnss_sats_nlos`` and LOS falsely removed ``sum
  gnss_mitigated_los / sum (gnss_sats_received - gnss_sats_nlos)`` (``3dma-weight`` down-weights
  these rather than dropping them); RAIM, satellites excluded per acquisition (loose: the FDE,
  tight: the per-satellite gates; which of them were NLOS is not recorded);
* time with a fix: the mean of ``gnss_fix`` (>= 4 received satellites loose, >= 2 tight), less
  the acquisitions RAIM flagged (loose: a flagged fix is not fused) and, for ``3dma-exclude``,
  those with fewer than 4 (2) satellites left after the exclusion;
* RAIM (loose): the median HPL and the fraction of recorded times at which the filter's true
  horizontal error exceeds the latest fix's HPL (the fix's own error is not recorded);
* the wall time of each task (one point x its runs) from the sweep's task log: the first task
  of each route x estimator compiles the shared program, the others reuse it.

``--gates``: a folder of point runs (``urbannav run ... -o DIR/NAME``, see docs/gnss-defences.md)
with the gate's counts ``gate_tested`` / ``gate_rejected`` (a sweep does not record them).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from urbannav.results.metrics import nees_band
from urbannav.sweeps import open_result

CLASS_COLOURS = {
    (1, 1): "#ffffff", (1, 2): "#ffffff", (1, 3): "#ffffff",
    (2, 1): "#d9e8f5", (2, 2): "#f5e3c8", (2, 3): "#dcefd9",
    (3, 1): "#9ec3e6", (3, 2): "#f0c58a", (3, 3): "#a8d8a0",
}  # fmt: skip
MAX_TRANSITIONS = 8  # transitions listed per row (all of them enter the mean)


def horizontal_sq(pt):
    e = pt["truth"].values - pt["estimate"].values  # (run, time, state)
    return e[..., 0] ** 2 + e[..., 1] ** 2  # (run, time)


def transitions(pt, t):
    """Recorded indices where the (ALT, SL) class of run 0's true position changes."""
    a, s = pt["alt_class"].values[0], pt["sl_class"].values[0]
    return [
        (i, float(t[i]), (int(a[i - 1]), int(s[i - 1])), (int(a[i]), int(s[i])))
        for i in range(1, t.size)
        if (a[i], s[i]) != (a[i - 1], s[i - 1])
    ]


def var(pt, name):
    return pt[name].values if name in pt else None


def receiver_rows(pt, defence: str) -> dict:
    """Removal fractions, fix time, RAIM figures of one point (module doc)."""
    rec, nlos, fix = var(pt, "gnss_sats_received"), var(pt, "gnss_sats_nlos"), var(pt, "gnss_fix")
    tight = defence.startswith("tight")
    out = {"nlos_removed": np.nan, "los_removed": np.nan, "raim_excl": np.nan, "hpl_med": np.nan,
           "over_hpl": np.nan, "raim_flag": np.nan}  # fmt: skip
    # the defence's diagnostics are NaN at the first acquisition (no prior yet): the fix time
    # is over the recorded times where all of them are finite
    extra = [v for v in ("gnss_mitigated_nlos", "gnss_raim_flagged") if v in pt]
    ok = np.isfinite(rec)
    if ("3dma" in defence or "raim" in defence) and extra:
        ok = ok & np.isfinite(var(pt, extra[0] if "3dma" in defence else "gnss_raim_excluded"))
    usable = np.where(ok, fix, 0.0)
    if "3dma" in defence:
        mn, ml = var(pt, "gnss_mitigated_nlos"), var(pt, "gnss_mitigated_los")
        out["nlos_removed"] = np.nansum(mn) / max(np.nansum(nlos), 1e-12)
        out["los_removed"] = np.nansum(ml) / max(np.nansum(rec - nlos), 1e-12)
        if "exclude" in defence:
            left = rec - mn - ml
            usable = np.where(ok, (left >= (2 if tight else 4)).astype(float), 0.0)
    elif "none" in defence or "gate" in defence or "shadow" in defence:
        out["nlos_removed"], out["los_removed"] = 0.0, 0.0
    if "raim" in defence:
        ex = var(pt, "gnss_raim_excluded")
        out["raim_excl"] = float(np.nanmean(ex))
        if not tight:
            fl, hpl = var(pt, "gnss_raim_flagged"), var(pt, "gnss_hpl_m")
            out["raim_flag"] = float(np.nanmean(fl))
            usable = np.where(ok & (fl < 0.5), usable, 0.0)
            err = np.sqrt(horizontal_sq(pt))
            good = np.isfinite(hpl) & ok
            out["hpl_med"] = float(np.median(hpl[good])) if good.any() else np.nan
            out["over_hpl"] = float(np.mean(err[good] > hpl[good])) if good.any() else np.nan
    out["fix"] = float(np.sum(usable) / np.sum(ok))
    return out


def fmt(x, f="{:.2f}", pct=False):
    if x is None or not np.isfinite(x):
        return "-"
    return f"{100 * x:.0f} %" if pct else f.format(x)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("result")
    ap.add_argument("--figures", default=None)
    ap.add_argument("--gates", default=None, help="folder of point runs with the gate counts")
    a = ap.parse_args()
    ds = open_result(a.result)
    runs = ds.sizes["run"]
    t = ds.time.values
    dt_rec = float(t[1] - t[0])
    lag = int(round(1.0 / dt_rec))
    band = nees_band(runs)
    band2 = nees_band(runs, dof=2)
    late = t >= 2.0
    print(f"{runs} runs per point; recording every {dt_rec:g} s; t = 0 .. {t[-1]:g} s; "
          f"NEES 95 % band of the {runs}-run mean: [{band[0]:.2f}, {band[1]:.2f}] (12 states), "
          f"[{band2[0]:.2f}, {band2[1]:.2f}] (x_N, x_E)\n")  # fmt: skip
    for route in ds["route"].values:
        p0 = ds.sel(route=route, defence=ds["defence"].values[0], filter=ds["filter"].values[0])
        tr = transitions(p0, t)
        desc = ", ".join(f"{x:.1f} s {c0}->{c1}" for _, x, c0, c1 in tr)
        print(f"## route: {route}")
        print(f"class transitions (ALT, SL) of the true path ({len(tr)}): {desc}")
        ac = p0["alt_class"].values[0]
        print("ALT classes along run 0: " + ", ".join(
            f"ALT-{c} {100 * np.mean(ac == c):.0f} %" for c in (1, 2, 3)))  # fmt: skip
        rec, nl = p0["gnss_sats_received"].values, p0["gnss_sats_nlos"].values
        print(f"received satellites median {np.nanmedian(rec):.0f} (min {np.nanmin(rec):.0f}), "
              f"NLOS median {np.nanmedian(nl):.0f} (max {np.nanmax(nl):.0f}), NLOS share "
              f"{np.nansum(nl) / np.nansum(rec):.2f}\n")  # fmt: skip
        print("| defence | filter | final hor. RMS (m) +- se | hor. RMS t >= 2 s | RMS 1 s after "
              "transitions (mean; first ones) | NEES mean / in band | hor. NEES mean / in band | "
              "NLOS removed | "
              "LOS falsely removed | RAIM excl. / fix | time with a fix |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        raim_rows = []
        for dfn in ds["defence"].values:
            for filt in ds["filter"].values:
                pt = ds.sel(route=route, defence=dfn, filter=filt)
                sq = horizontal_sq(pt)
                if not np.isfinite(sq).any():
                    print(f"| {dfn} | {filt} | (not run) |||||||||")
                    continue
                fin = sq[:, -1]
                rms = np.sqrt(np.mean(fin))
                se = fin.std(ddof=1) / (2 * rms * np.sqrt(runs)) if runs > 1 else np.nan
                trms = np.sqrt(np.mean(sq[:, late]))
                after = [np.sqrt(sq[:, min(i + lag, sq.shape[1] - 1)].mean()) for i, *_ in tr]
                aft = (f"{np.mean(after):.1f}; " + " ".join(f"{x:.1f}" for x in
                       after[:MAX_TRANSITIONS])) if after else "-"  # fmt: skip
                nees_t = np.nanmean(pt["nees"].values, axis=0)
                inb = np.mean((nees_t >= band[0]) & (nees_t <= band[1]))
                s = pt["std"].values
                e = pt["truth"].values - pt["estimate"].values
                hn = np.mean(e[..., 0] ** 2 / s[..., 0] ** 2 + e[..., 1] ** 2 / s[..., 1] ** 2, 0)
                hinb = np.mean((hn >= band2[0]) & (hn <= band2[1]))
                r = receiver_rows(pt, str(dfn))
                print(f"| {dfn} | {filt} | {rms:.2f} +- {se:.2f} | {trms:.2f} | {aft} | "
                      f"{np.nanmean(nees_t):.3g} / {100 * inb:.0f} % | {np.mean(hn):.1f} / {100 * hinb:.0f} % | "
                      f"{fmt(r['nlos_removed'], pct=True)} | {fmt(r['los_removed'], pct=True)} | "
                      f"{fmt(r['raim_excl'])} | {100 * r['fix']:.0f} % |")  # fmt: skip
                if np.isfinite(r["hpl_med"]):
                    raim_rows.append((dfn, filt, r))
        if raim_rows:
            print("\n| RAIM (loose) | filter | median HPL (m) | epochs with filter error > HPL | "
                  "fixes flagged (not fused) |")  # fmt: skip
            print("|---|---|---|---|---|")
            for dfn, filt, r in raim_rows:
                print(f"| {dfn} | {filt} | {r['hpl_med']:.1f} | {100 * r['over_hpl']:.1f} % | "
                      f"{100 * r['raim_flag']:.0f} % |")  # fmt: skip
        print()
    man = json.loads((Path(a.result) / "manifest.json").read_text())
    el = float(ds.attrs.get("elapsed_s", man.get("elapsed_s", np.nan)))
    print(f"study elapsed: {el:.0f} s")
    timings(Path(a.result), ds)
    if a.gates:
        gates(Path(a.gates))
    if a.figures:
        figures(ds, Path(a.figures))


def timings(result: Path, ds) -> None:
    """Per task wall time (s); the first task of a route x estimator compiles the program. The
    execution-only tasks give the run-steps per second of each defence."""
    rows = [json.loads(x) for x in (result / "tasks.jsonl").read_text().splitlines() if x]
    steps = int(round(float(ds.time.values[-1]) / 0.01))
    runs = ds.sizes["run"]
    seen, first, by = set(), [], {}
    for r in rows:
        lab = r["labels"]
        key = (lab["route"], lab["filter"])
        if key not in seen:
            seen.add(key)
            first.append((key, r["elapsed_s"], lab["defence"]))
            continue
        by.setdefault((lab["route"], lab["filter"]), {})[lab["defence"]] = r["elapsed_s"]
    print("\nfirst task of each route x estimator (trace + compile + run):")
    for (rt, f), e, d in first:
        print(f"  {rt} {f} ({d}): {e:.1f} s")
    print(f"\n| route | filter | task wall time (s) per defence, execution only ({runs} runs x "
          f"{steps} steps) |")  # fmt: skip
    print("|---|---|---|")
    for (rt, f), d in by.items():
        print(f"| {rt} | {f} | " + ", ".join(f"{k} {v:.1f}" for k, v in d.items()) + " |")
    # against "tight none" (the first execution-only task without a defence) of the same
    # route x estimator: the cost of switching a defence on inside the shared program
    names = [str(x) for x in ds["defence"].values]
    print("\n| defence | task time / tight none's, median (min-max) over routes x estimators | "
          "run-steps/s, median |")  # fmt: skip
    print("|---|---|---|")
    for n in names:
        r = [d[n] / d["tight none"] for d in by.values() if n in d and "tight none" in d]
        v = [runs * steps / d[n] for d in by.values() if n in d]
        if r:
            print(f"| {n} | {np.median(r):.2f} ({min(r):.2f}-{max(r):.2f}) | "
                  f"{np.median(v):.0f} |")  # fmt: skip


def gates(folder: Path) -> None:
    """Gate counts of the point runs in ``folder`` (one sub-folder per run)."""
    from urbannav.results import read_result

    print("\n| point run (gate_sigma = 5) | gnss measurements tested | rejected | share |")
    print("|---|---|---|---|")
    for d in sorted(p for p in folder.iterdir() if p.is_dir()):
        ds = read_result(d)
        s = list(ds["sensor"].values).index("gnss")
        te = ds["gate_tested"].values[:, -1, s].astype(float)
        rj = ds["gate_rejected"].values[:, -1, s].astype(float)
        print(f"| {d.name} | {te.mean():.1f} | {rj.mean():.1f} | "
              f"{100 * rj.sum() / max(te.sum(), 1):.0f} % |")  # fmt: skip


def shade(ax, pt, t):
    a, s = pt["alt_class"].values[0], pt["sl_class"].values[0]
    start = 0
    for i in range(1, t.size + 1):
        if i == t.size or (a[i], s[i]) != (a[start], s[start]):
            c = CLASS_COLOURS.get((int(a[start]), int(s[start])), "#ffffff")
            ax.axvspan(t[start], t[min(i, t.size - 1)], color=c, lw=0, zorder=0)
            start = i


def figures(ds, out: Path) -> None:
    """Per route: horizontal RMS error against time for each defence, one panel per
    estimator x coupling, the ALT/SL class shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    t = ds.time.values
    colours = {"none": "k", "gate 5": "tab:orange", "raim": "tab:purple",
               "3dma-exclude": "tab:blue", "3dma-weight": "tab:green",
               "shadow matching": "tab:red"}  # fmt: skip
    filts = list(ds["filter"].values)
    for route in ds["route"].values:
        fig, axes = plt.subplots(len(filts), 2, figsize=(11, 2.4 * len(filts)), sharex=True,
                                 squeeze=False)  # fmt: skip
        for i, filt in enumerate(filts):
            for j, coup in enumerate(("loose", "tight")):
                ax = axes[i, j]
                shade(ax, ds.sel(route=route, defence=ds["defence"].values[0], filter=filt), t)
                for dfn in ds["defence"].values:
                    if not str(dfn).startswith(coup):
                        continue
                    name = str(dfn).split(" ", 1)[1]
                    sq = horizontal_sq(ds.sel(route=route, defence=dfn, filter=filt))
                    if np.isfinite(sq).any():
                        ax.plot(t, np.sqrt(np.nanmean(sq, 0)), color=colours.get(name, "grey"),
                                lw=1.0, label=name)  # fmt: skip
                ax.set_yscale("log")
                ax.set_title(f"{route}, {filt}, {coup}", fontsize=9)
                if j == 0:
                    ax.set_ylabel("hor. RMS (m)")
        axes[0, 0].legend(fontsize=7, ncol=2)
        for ax in axes[-1]:
            ax.set_xlabel("time (s); shading: ALT/SL class (white ALT-1)")
        fig.tight_layout()
        name = f"gnss_defences_{route}.png"
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        print(f"wrote {out / name}")


if __name__ == "__main__":
    main()
