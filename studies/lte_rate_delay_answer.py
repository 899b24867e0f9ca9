"""Tables and figures of the shipped LTE study (``studies/lte_rate_delay.toml``) for docs/.

    python studies/lte_rate_delay_answer.py results/lte_rate_delay [--figures docs/figures]

Prints, per environment and filter, the final (t = 20 s) RMS horizontal position error and the
filter's horizontal 1-sigma for every LTE rate x delay, with the change against LTE off (the
same run keys at every point: paired differences, with a 95% paired-bootstrap interval),
and draws the heat maps and line plots.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from urbannav.sweeps import open_result
from urbannav.sweeps.plot import plot_heatmap, plot_lines


def _horizontal(da):
    return np.hypot(da.sel(state="x_N"), da.sel(state="x_E"))


def paired_change_ci(ds, sel_a: dict, sel_b: dict, *, n_boot: int = 2000, seed: int = 0):
    """95% bootstrap interval of ``rms_b / rms_a - 1`` (final horizontal RMS), resampling the
    runs jointly (run i has the same keys at every point: a paired comparison)."""
    from urbannav.results.metrics import estimation_error

    def sq(sel):
        pt = ds.sel(sel).isel(time=-1)
        e = estimation_error(pt["truth"].values, pt["estimate"].values)
        return e[:, 0] ** 2 + e[:, 1] ** 2  # (run,)

    a, b = sq(sel_a), sq(sel_b)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, a.size, size=(n_boot, a.size))
    ratio = np.sqrt(b[idx].mean(axis=1) / a[idx].mean(axis=1)) - 1
    return np.percentile(ratio, [2.5, 97.5])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("result")
    ap.add_argument("--figures", default=None)
    a = ap.parse_args()
    ds = open_result(a.result)
    rms = ds["rms_horizontal_final"]
    sig = _horizontal(ds["sigma_final"])
    # the three "off" points (one per delay) must be the same computation
    off = rms.sel(lte_rate_hz="off")
    same = bool((off == off.isel(lte_delay_s=0)).all())
    print(f"LTE-off points identical across delays: {same}\n")
    delays = list(ds.lte_delay_s.values)
    for env in ds.environment.values:
        for filt in ds["filter"].values:
            r = rms.sel(environment=env, filter=filt)
            s = sig.sel(environment=env, filter=filt)
            r0 = float(r.sel(lte_rate_hz="off").isel(lte_delay_s=0))
            s0 = float(s.sel(lte_rate_hz="off").isel(lte_delay_s=0))
            print(f"### {env}, {filt.upper()}: LTE off: RMS {r0:.2f} m, 1-sigma {s0:.2f} m\n")
            print("| LTE rate (Hz) | " + " | ".join(f"delay {d:g} s" for d in delays) + " |")
            print("|---|" + "---|" * len(delays))
            for rate in ds.lte_rate_hz.values:
                if rate == "off":
                    continue
                cells = []
                for d in delays:
                    v = float(r.sel(lte_rate_hz=rate, lte_delay_s=d))
                    sv = float(s.sel(lte_rate_hz=rate, lte_delay_s=d))
                    lo, hi = paired_change_ci(
                        ds,
                        {
                            "environment": env,
                            "filter": filt,
                            "lte_rate_hz": "off",
                            "lte_delay_s": d,
                        },
                        {"environment": env, "filter": filt, "lte_rate_hz": rate, "lte_delay_s": d},
                    )
                    cells.append(
                        f"{v:.2f} m ({100 * (v / r0 - 1):+.0f}% [{100 * lo:+.0f}, {100 * hi:+.0f}]),"
                        f" σ {sv:.2f} m"
                    )
                print(f"| {rate} | " + " | ".join(cells) + " |")
            print()
    if a.figures:
        out = Path(a.figures)
        for env, tag in zip(ds.environment.values, ("low", "high"), strict=False):
            for filt in ds["filter"].values:
                sel = {"environment": str(env), "filter": str(filt)}
                plot_heatmap(
                    ds,
                    out / f"lte_{tag}_{filt}_heatmap.png",
                    metric="rms_horizontal_final",
                    x="lte_delay_s",
                    y="lte_rate_hz",
                    sel=sel,
                )
                plot_lines(
                    ds,
                    out / f"lte_{tag}_{filt}_lines.png",
                    metric="rms_horizontal_final",
                    x="lte_rate_hz",
                    lines="lte_delay_s",
                    sel=sel,
                )
        print(f"figures in {out}")


if __name__ == "__main__":
    main()
