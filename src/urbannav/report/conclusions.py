"""The paper's conclusions (Secs. V-VI, Appendix B), each checked against our numbers.

Each check returns a :class:`Finding`: whether our results reproduce the statement, the numbers
behind the verdict, and the figures that show it. The thresholds are stated in the text of each
finding so a reader can disagree with them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import xarray as xr


class Finding(NamedTuple):
    claim: str
    reproduced: bool | None  #: None: not enough data to decide
    evidence: str
    figures: tuple[str, ...]
    key: str = ""  #: the finding's name: its explanation in :data:`WHY` (by key, not order)


def _final(ds: xr.Dataset, st: str) -> float:
    return float(ds.rms_final.sel(state=st))


def _mean_over_time(ds: xr.Dataset, st: str) -> float:
    return float(ds.rms_error.sel(state=st).mean())


def lte_barely_changes_rms_but_shrinks_bounds(
    res: Mapping[str, Mapping[str, xr.Dataset]],
) -> Finding:
    """Sec. V.A: tests 1 vs 2 — RMS within 25 %, and the final 1-sigma smaller with LTE."""
    claim = "LTE barely changes the RMS position error but shrinks the 3-sigma bounds (Sec. V.A, Fig. 14)."
    lines = []
    ok_rms, ok_sig = [], []
    for col in ("ekf_delay", "enkf_delay"):
        if col not in res.get("test1", {}) or col not in res.get("test2", {}):
            continue
        a, b = res["test1"][col], res["test2"][col]
        for st in ("x_N", "x_E"):
            ra, rb = _final(a, st), _final(b, st)
            sa = float(a.sigma_rms.sel(state=st)[-1])
            sb = float(b.sigma_rms.sel(state=st)[-1])
            rel = abs(rb - ra) / max(ra, 1e-12)
            ok_rms.append(rel <= 0.25)
            ok_sig.append(sb < sa)
            lines.append(
                f"{col} {st}: RMS {ra:.2f} -> {rb:.2f} m ({100 * rel:.0f} % change); "
                f"final sigma {sa:.3f} -> {sb:.3f} m"
            )
    if not lines:
        return Finding(claim, None, "tests 1 and 2 not run", ("fig14_lte_bounds.png",), "lte")
    return Finding(
        claim,
        bool(all(ok_rms) and all(ok_sig)),
        "; ".join(lines) + " (criteria: RMS change <= 25 %, sigma smaller with LTE).",
        ("fig12_open_space.png", "fig13_open_space_lte.png", "fig14_lte_bounds.png"),
        "lte",
    )


def enkf_starts_lower_then_drifts(res: Mapping[str, Mapping[str, xr.Dataset]]) -> Finding:
    """Sec. V.A: ENKF initial RMS far below the EKF's; final within a factor 1.5 of it."""
    claim = (
        "The ENKF starts with a much lower RMS error than the EKF (it averages the whole initial "
        "ensemble) and drifts up to EKF levels (Sec. V.A)."
    )
    lines, oks = [], []
    for t in ("test1", "test2", "test3", "test4"):
        r = res.get(t, {})
        if "ekf_delay" not in r or "enkf_delay" not in r:
            continue
        e, n = r["ekf_delay"], r["enkf_delay"]
        for st in ("x_N", "x_E"):
            e0, n0 = float(e.rms_error.sel(state=st)[0]), float(n.rms_error.sel(state=st)[0])
            ef, nf = _final(e, st), _final(n, st)
            ok = (n0 < 0.5 * e0) and (nf / ef < 1.5) and (nf / ef > 1 / 1.5) and nf > n0
            oks.append(ok)
            lines.append(
                f"{t} {st}: t=0 EKF {e0:.2f} / ENKF {n0:.2f} m; t=end {ef:.2f} / {nf:.2f} m"
            )
    if not lines:
        return Finding(claim, None, "no EKF/ENKF pairs run", (), "enkf")
    return Finding(
        claim,
        bool(np.mean(oks) >= 0.75),
        "; ".join(lines)
        + f" ({sum(oks)}/{len(oks)} pairs meet: ENKF t=0 < half the EKF's, final within x1.5, growing).",
        ("fig12_open_space.png", "fig15_high_canyon.png", "fig16_low_canyon.png"),
        "enkf",
    )


def canyon_exceeds_open(res: Mapping[str, Mapping[str, xr.Dataset]]) -> Finding:
    """Sec. V.B: canyon RMS (tests 3, 4) above open-space RMS (tests 1, 2), every column."""
    claim = "Canyon errors exceed open-space errors (Sec. V.B, Tables 9-10)."
    lines, oks = [], []
    for col in ("ekf_no_delay", "ekf_delay", "enkf_delay"):
        opens = [res[t][col] for t in ("test1", "test2") if col in res.get(t, {})]
        cans = [res[t][col] for t in ("test3", "test4") if col in res.get(t, {})]
        if not opens or not cans:
            continue
        for st in ("x_N", "x_E"):
            o = max(_final(d, st) for d in opens)
            c = min(_final(d, st) for d in cans)
            oks.append(c > o)
            lines.append(f"{col} {st}: max open {o:.2f} m vs min canyon {c:.2f} m")
    if not lines:
        return Finding(claim, None, "tests not run", (), "canyon")
    return Finding(
        claim,
        bool(all(oks)),
        "; ".join(lines) + f" ({sum(oks)}/{len(oks)} comparisons have canyon > open).",
        ("fig15_high_canyon.png", "fig16_low_canyon.png"),
        "canyon",
    )


def descending_first_best(sin: Mapping[str, xr.Dataset]) -> Finding:
    """Sec. V.C: the descending-first sinusoid has lower time-averaged RMS than climbing-first and
    constant altitude (both x_N and x_E)."""
    claim = (
        "The descending-first sinusoid beats the climbing-first sinusoid and constant altitude "
        "(Sec. V.C, Fig. 17)."
    )
    need = ("sinusoid up", "sinusoid down", "constant 75 m")
    if any(n not in sin for n in need):
        return Finding(claim, None, "sinusoid runs missing", ("fig17_sinusoids.png",), "sinusoid")
    lines, oks = [], []
    for st in ("x_N", "x_E"):
        m = {n: _mean_over_time(sin[n], st) for n in need}
        oks.append(
            m["sinusoid down"] < m["sinusoid up"] and m["sinusoid down"] < m["constant 75 m"]
        )
        lines.append(
            f"{st} time-mean RMS: down {m['sinusoid down']:.2f}, up {m['sinusoid up']:.2f}, "
            f"constant {m['constant 75 m']:.2f} m"
        )
    return Finding(
        claim, bool(all(oks)), "; ".join(lines) + ".", ("fig17_sinusoids.png",), "sinusoid"
    )


def gain_error_falls_but_stays_large(
    norms: Mapping[int, np.ndarray], gain_norm: Mapping[int, np.ndarray]
) -> Finding:
    """Appendix B: the time-mean gain error decreases with N, and at the largest N it is still
    more than 10 % of the gain's own norm."""
    claim = (
        "The ensemble Kalman gain approximation error falls with the number of particles but "
        "stays large (Appendix B, Fig. B1)."
    )
    if len(norms) < 2:
        return Finding(claim, None, "gain study not run", ("figB1_gain_error.png",), "gain")
    ns = sorted(norms)
    means = [float(np.nanmean(norms[n])) for n in ns]
    rel = float(np.nanmean(norms[ns[-1]]) / np.nanmean(gain_norm[ns[-1]]))
    falls = all(b < a for a, b in zip(means, means[1:], strict=False))
    txt = ", ".join(f"N={n}: {m:.3g}" for n, m in zip(ns, means, strict=True))
    return Finding(
        claim,
        bool(falls and rel > 0.1),
        f"time-mean ||dK||_F {txt}; at N={ns[-1]} the error is {100 * rel:.0f} % of ||K||_F "
        "(criteria: strictly decreasing in N, and > 10 % of ||K|| at the largest N).",
        ("figB1_gain_error.png",),
        "gain",
    )


#: Why our numbers can differ from the paper's, by finding (shown when a claim is not reproduced),
#: keyed by :attr:`Finding.key`. Each statement rests on a measurement described in
#: docs/paper-notes.md.
WHY = {
    "lte": (
        "With the EKF the claim holds (RMS within a few per cent, final sigma smaller with LTE). "
        "Where it fails it is the ENKF column: see the ENKF finding below."
    ),
    "enkf": (
        "Our ENKF (the paper's variant: perturbed observations, sample P_zz, Eqs. B1-B2, no "
        "inflation or localisation) does start far below the EKF, but it does not settle at EKF "
        "levels: its lateral error grows to several metres while its own sigma shrinks well below "
        "the EKF's. Without any position sensor the ensemble spread of x_E still falls (1.0 m to "
        "about 0.5 m in 6 s at N = 1000) where the EKF's grows (1.0 m to 1.5 m): each of the "
        "~2.5 analyses per step (AHRS every step, ADS every second step) removes about 1/N of the "
        "spread along unobserved directions through spurious sample correlations, so the "
        "ensemble becomes overconfident and under-weights GPS and LTE. Fewer analyses per step "
        "keep more spread (AHRS at 50 Hz: sigma 0.84 m instead of 0.48 m). The paper's ENKF "
        "evidently lost less spread; its text does not say how often it ran the analysis or "
        "whether it stacked the sensors of one step into one analysis, which would do the same. "
        "The quick scale's 200 members make it worse than the paper's 1000."
    ),
    "canyon": (
        "The EKF columns reproduce it; the ENKF column does not, because its open-space error is "
        "already inflated by the ensemble collapse described above."
    ),
    "sinusoid": (
        "The effect is small in our realistic city: GPS is lost only in ALT-3 (below the "
        "shortest building) and its accuracy changes by class, and the city's geometry is ours "
        "(the paper's Fig. 11 gives no dimensions)."
    ),
    "gain": (
        "With few particles the ensemble's spread collapses (see the ENKF finding), which makes "
        "both gains small, so the time-mean error need not fall monotonically at small N."
    ),
}


def render(findings: list[Finding], header: str, why: Mapping[str, str] | None = None) -> str:
    """report.md text; ``why`` maps a finding's :attr:`~Finding.key` to the explanation shown
    when it is not reproduced (default :data:`WHY`). The order of ``why`` and of ``findings`` does
    not matter; a finding whose key has no explanation gets none."""
    why = WHY if why is None else why
    out = [header, ""]
    for f in findings:
        verdict = {True: "reproduced", False: "NOT reproduced", None: "not checked"}[f.reproduced]
        out.append(f"## {f.claim}")
        out.append("")
        out.append(f"**Verdict: {verdict}.** {f.evidence}")
        if f.reproduced is False and f.key in why:
            out.append("")
            out.append(f"*Why it differs:* {why[f.key]}")
        if f.figures:
            out.append("")
            out.append("Figures: " + ", ".join(f"[{p}]({p})" for p in f.figures))
        out.append("")
    return "\n".join(out)
