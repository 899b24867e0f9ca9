"""The paper's conclusions (Secs. V-VI, Appendix B), split into checks, each with its verdict.

A conclusion of the paper usually makes several statements, often about both filters at once
("the ENKF starts lower and drifts up to EKF levels"). Each statement is a :class:`Check` of one
filter column (or of all of them), with

* our numbers and the paper's (Tables 9-10 where it prints them, else the figure it shows),
* the criterion, stated in the report so that a reader can disagree with it,
* a verdict from the criterion's sub-comparisons (typically one per state x_N, x_E, or one per
  test): **reproduced** when every sub-comparison holds, **partly** when some do,
  **not reproduced** when none does, **not checked** when there is no data
  (:func:`grade`),
* a one-sentence reason where the verdict is not "reproduced" (:data:`WHY`, by check name).

A :class:`Finding` is one conclusion of the paper: its checks, and a verdict combined from them
(:func:`combine`: reproduced / not reproduced when all checked ones agree, else partly).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import NamedTuple

import numpy as np
import xarray as xr

from urbannav.report.published import COLUMN_TITLES, PUBLISHED_RMS

REPRODUCED = "reproduced"
PARTLY = "partly"
NOT_REPRODUCED = "not reproduced"
NOT_CHECKED = "not checked"
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, NOT_CHECKED)


class Check(NamedTuple):
    """One statement of a conclusion, for one filter column (``filter``: its title)."""

    key: str  #: the check's name, e.g. ``"enkf.settles"``: its reason in :data:`WHY`
    statement: str
    filter: str
    verdict: str  #: one of :data:`VERDICTS`
    ours: str
    paper: str
    criterion: str


class Finding(NamedTuple):
    """One conclusion of the paper and its checks."""

    claim: str
    checks: tuple[Check, ...]
    figures: tuple[str, ...]
    key: str = ""

    @property
    def verdict(self) -> str:
        return combine(c.verdict for c in self.checks)

    @property
    def reproduced(self) -> bool | None:
        """True / False / None (not checked); "partly" counts as False."""
        v = self.verdict
        return None if v == NOT_CHECKED else v == REPRODUCED

    @property
    def evidence(self) -> str:
        return "; ".join(f"{c.statement} ({c.filter}): {c.ours}" for c in self.checks)


def grade(oks: Iterable[bool]) -> str:
    """Verdict of one check from its sub-comparisons: all hold -> reproduced, some -> partly,
    none -> not reproduced, no data -> not checked."""
    oks = [bool(o) for o in oks]
    if not oks:
        return NOT_CHECKED
    if all(oks):
        return REPRODUCED
    return PARTLY if any(oks) else NOT_REPRODUCED


def combine(verdicts: Iterable[str]) -> str:
    """A conclusion's verdict from its checks' (the not-checked ones ignored)."""
    vs = [v for v in verdicts if v != NOT_CHECKED]
    if not vs:
        return NOT_CHECKED
    if all(v == REPRODUCED for v in vs):
        return REPRODUCED
    if all(v == NOT_REPRODUCED for v in vs):
        return NOT_REPRODUCED
    return PARTLY


def _final(ds: xr.Dataset, st: str) -> float:
    return float(ds.rms_final.sel(state=st))


def _first(ds: xr.Dataset, st: str) -> float:
    return float(ds.rms_error.sel(state=st)[0])


def _mean_over_time(ds: xr.Dataset, st: str) -> float:
    return float(ds.rms_error.sel(state=st).mean())


def _pub(test: str, col: str, st: str) -> float:
    return PUBLISHED_RMS.get(test, {}).get(col, (np.nan, np.nan))[0 if st == "x_N" else 1]


_STATES = ("x_N", "x_E")


# --------------------------------------------------------------------------- Sec. V.A, LTE
def lte_barely_changes_rms_but_shrinks_bounds(
    res: Mapping[str, Mapping[str, xr.Dataset]],
) -> Finding:
    """Sec. V.A, tests 1 vs 2, per filter: the final RMS changes by at most 25 % with LTE, and
    the final 1-sigma (root-mean-square over runs of the filter's own sigma) is smaller."""
    claim = (
        "LTE barely changes the RMS position error but shrinks the 3-sigma bounds "
        "(Sec. V.A, Fig. 14)."
    )
    checks = []
    for col in ("ekf_delay", "enkf_delay"):
        title = COLUMN_TITLES[col]
        if col not in res.get("test1", {}) or col not in res.get("test2", {}):
            continue
        a, b = res["test1"][col], res["test2"][col]
        ok_rms, ok_sig, ours_rms, ours_sig, pub = [], [], [], [], []
        for st in _STATES:
            ra, rb = _final(a, st), _final(b, st)
            sa, sb = float(a.sigma_rms.sel(state=st)[-1]), float(b.sigma_rms.sel(state=st)[-1])
            rel = abs(rb - ra) / max(ra, 1e-12)
            ok_rms.append(rel <= 0.25)
            ok_sig.append(sb < sa)
            ours_rms.append(f"{st} {ra:.2f} -> {rb:.2f} m ({100 * rel:.0f} %)")
            ours_sig.append(f"{st} {sa:.3f} -> {sb:.3f} m")
            pa, pb = _pub("test1", col, st), _pub("test2", col, st)
            pub.append(f"{st} {pa:.2f} -> {pb:.2f} m ({100 * abs(pb - pa) / pa:.0f} %)")
        checks.append(
            Check(
                "lte.rms",
                "RMS barely changes with LTE",
                title,
                grade(ok_rms),
                "; ".join(ours_rms),
                "; ".join(pub) + " (Table 9)",
                "final RMS changes by <= 25 % (each of x_N, x_E)",
            )
        )
        checks.append(
            Check(
                "lte.bounds",
                "bounds shrink with LTE",
                title,
                grade(ok_sig),
                "final 1-sigma " + "; ".join(ours_sig),
                "smaller with LTE (Fig. 14, no numbers)",
                "final 1-sigma smaller in test 2 than in test 1 (each of x_N, x_E)",
            )
        )
    if not checks:
        checks = [
            Check(
                "lte.rms",
                "RMS barely changes with LTE",
                "-",
                NOT_CHECKED,
                "tests 1 and 2 not run",
                "",
                "",
            )
        ]
    return Finding(
        claim,
        tuple(checks),
        ("fig12_open_space.png", "fig13_open_space_lte.png", "fig14_lte_bounds.png"),
        "lte",
    )


# --------------------------------------------------------------------------- Sec. V.A, ENKF
def enkf_starts_lower_then_drifts(res: Mapping[str, Mapping[str, xr.Dataset]]) -> Finding:
    """Sec. V.A / V.B, tests 1-4, ENKF (delay) against EKF (delay), one sub-comparison per test
    and state: (a) the ENKF's RMS at t = 0 is below half the EKF's (the paper's own set-up:
    both drawn around the true state, the ENKF's mean averages the whole initial ensemble);
    (b) the ENKF's RMS grows (final > initial); (c) the ENKF's final RMS is within a factor 1.5
    of the EKF's."""
    claim = (
        "The ENKF starts with a much lower RMS error than the EKF (it averages the whole initial "
        "ensemble) and drifts up to EKF levels (Sec. V.A)."
    )
    start, grow, settle = [], [], []
    o_start, o_grow, o_settle, p_settle = [], [], [], []
    for t in ("test1", "test2", "test3", "test4"):
        r = res.get(t, {})
        if "ekf_delay" not in r or "enkf_delay" not in r:
            continue
        e, n = r["ekf_delay"], r["enkf_delay"]
        for st in _STATES:
            e0, n0 = _first(e, st), _first(n, st)
            ef, nf = _final(e, st), _final(n, st)
            ratio = nf / max(ef, 1e-12)
            start.append(n0 < 0.5 * e0)
            grow.append(nf > n0)
            settle.append(1 / 1.5 < ratio < 1.5)
            o_start.append(f"{t} {st} {n0:.2f} vs {e0:.2f} m")
            o_grow.append(f"{t} {st} {n0:.2f} -> {nf:.2f} m")
            o_settle.append(f"{t} {st} x{ratio:.2f}")
            pr = _pub(t, "enkf_delay", st) / _pub(t, "ekf_delay", st)
            p_settle.append(f"{t} {st} x{pr:.2f}")
    title = "ENKF (delay) vs EKF (delay)"
    checks = (
        Check(
            "enkf.starts_lower",
            "ENKF starts far below the EKF",
            title,
            grade(start),
            "t = 0 RMS ENKF vs EKF: " + "; ".join(o_start),
            "ENKF near zero at t = 0 (Figs. 12, 15, 16; Sec. V.A: the set-up, both filters "
            "drawn around the true initial state)",
            "ENKF RMS at t = 0 < half the EKF's (tests 1-4, each of x_N, x_E)",
        ),
        Check(
            "enkf.grows",
            "ENKF error grows during the flight",
            "ENKF (delay)",
            grade(grow),
            "; ".join(o_grow),
            "increases (Figs. 12, 15, 16)",
            "ENKF final RMS > its RMS at t = 0",
        ),
        Check(
            "enkf.settles",
            "ENKF settles at EKF levels",
            title,
            grade(settle),
            "final RMS ratio ENKF/EKF: " + "; ".join(o_settle),
            "final ratio: " + "; ".join(p_settle) + " (Tables 9-10)",
            "ENKF final RMS within a factor 1.5 of the EKF's (tests 1-4, each of x_N, x_E)",
        ),
    )
    return Finding(
        claim,
        checks,
        ("fig12_open_space.png", "fig15_high_canyon.png", "fig16_low_canyon.png"),
        "enkf",
    )


# --------------------------------------------------------------------------- Sec. V.B, canyons
def canyon_exceeds_open(res: Mapping[str, Mapping[str, xr.Dataset]]) -> Finding:
    """Sec. V.B, per filter column: the smallest canyon RMS (tests 3, 4) exceeds the largest
    open-space RMS (tests 1, 2), each of x_N, x_E."""
    claim = "Canyon errors exceed open-space errors (Sec. V.B, Tables 9-10)."
    checks = []
    for col in ("ekf_no_delay", "ekf_delay", "enkf_delay"):
        opens = [t for t in ("test1", "test2") if col in res.get(t, {})]
        cans = [t for t in ("test3", "test4") if col in res.get(t, {})]
        if not opens or not cans:
            continue
        oks, ours, pub = [], [], []
        for st in _STATES:
            o = max(_final(res[t][col], st) for t in opens)
            c = min(_final(res[t][col], st) for t in cans)
            oks.append(c > o)
            ours.append(f"{st} max open {o:.2f} m vs min canyon {c:.2f} m")
            po = max(_pub(t, col, st) for t in opens)
            pc = min(_pub(t, col, st) for t in cans)
            pub.append(f"{st} {po:.2f} vs {pc:.2f} m")
        checks.append(
            Check(
                f"canyon.{col}",
                "canyon RMS above open-space RMS",
                COLUMN_TITLES[col],
                grade(oks),
                "; ".join(ours),
                "; ".join(pub) + " (Tables 9-10)",
                "smallest canyon final RMS > largest open-space final RMS (each of x_N, x_E)",
            )
        )
    if not checks:
        checks = [
            Check(
                "canyon.ekf_delay",
                "canyon RMS above open-space RMS",
                "-",
                NOT_CHECKED,
                "tests not run",
                "",
                "",
            )
        ]
    return Finding(
        claim, tuple(checks), ("fig15_high_canyon.png", "fig16_low_canyon.png"), "canyon"
    )


# --------------------------------------------------------------------------- Sec. V.C
def descending_first_best(sin: Mapping[str, xr.Dataset]) -> Finding:
    """Sec. V.C, EKF (delay): the descending-first sinusoid's time-mean RMS is below the
    climbing-first sinusoid's and below constant altitude's, each of x_N, x_E."""
    claim = (
        "The descending-first sinusoid beats the climbing-first sinusoid and constant altitude "
        "(Sec. V.C, Fig. 17)."
    )
    need = ("sinusoid up", "sinusoid down", "constant 75 m")
    title = COLUMN_TITLES["ekf_delay"]
    if any(n not in sin for n in need):
        c = Check("sinusoid.up", "beats climbing-first", title, NOT_CHECKED, "runs missing", "", "")
        return Finding(claim, (c,), ("fig17_sinusoids.png",), "sinusoid")
    m = {st: {n: _mean_over_time(sin[n], st) for n in need} for st in _STATES}
    checks = []
    for key, other, statement in (
        ("sinusoid.up", "sinusoid up", "descending-first beats climbing-first"),
        ("sinusoid.constant", "constant 75 m", "descending-first beats constant 75 m"),
    ):
        oks = [m[st]["sinusoid down"] < m[st][other] for st in _STATES]
        ours = "; ".join(
            f"{st} time-mean RMS: down {m[st]['sinusoid down']:.2f}, "
            f"{'up' if other == 'sinusoid up' else 'constant'} {m[st][other]:.2f} m"
            for st in _STATES
        )
        checks.append(
            Check(
                key,
                statement,
                title,
                grade(oks),
                ours,
                "lower throughout (Figs. 17a, 17b, no numbers)",
                "time-mean RMS of the descending-first path lower (each of x_N, x_E)",
            )
        )
    return Finding(claim, tuple(checks), ("fig17_sinusoids.png",), "sinusoid")


# --------------------------------------------------------------------------- Appendix B
def gain_error_falls_but_stays_large(
    norms: Mapping[int, np.ndarray],
    gain_norm: Mapping[int, np.ndarray],
    forms: Mapping[str, Mapping[int, np.ndarray]] | None = None,
) -> Finding:
    """Appendix B: (a) the time-mean gain error falls from each N to the next larger one;
    (b) at the largest N it is still more than 10 % of the gain's own norm.

    ``forms``: further forms of the error (e.g. ``"normalised"``, ``"vs EKF P"``), ``form -> N
    -> (n,)``; their time means and minima are shown beside the raw one, with the form whose
    minimum at the largest N is closest to the paper's "minimum of five"."""
    claim = (
        "The ensemble Kalman gain approximation error falls with the number of particles but "
        "stays large (Appendix B, Fig. B1)."
    )
    fig = ("figB1_gain_error.png",)
    if len(norms) < 2:
        c = Check(
            "gain.falls", "error falls with N", "ENKF", NOT_CHECKED, "gain study not run", "", ""
        )
        return Finding(claim, (c,), fig, "gain")
    ns = sorted(norms)
    means = [float(np.nanmean(norms[n])) for n in ns]
    falls = [b < a for a, b in zip(means, means[1:], strict=False)]
    rel = float(np.nanmean(norms[ns[-1]]) / np.nanmean(gain_norm[ns[-1]]))
    txt = ", ".join(f"N={n}: {m:.3g}" for n, m in zip(ns, means, strict=True))
    extra = ""
    if forms:
        parts = []
        for name, by_n in forms.items():
            if ns[-1] in by_n:
                v = np.asarray(by_n[ns[-1]], float)
                v = v[np.isfinite(v) & (v > 0)]
                if v.size:
                    parts.append((name, float(np.mean(v)), float(np.min(v))))
        v = np.asarray(norms[ns[-1]], float)
        v = v[np.isfinite(v) & (v > 0)]
        if v.size:
            parts.insert(0, ("raw Frobenius", float(np.mean(v)), float(np.min(v))))
        if parts:
            closest = min(parts, key=lambda p: abs(p[2] - 5.0))
            extra = (
                f"; at N={ns[-1]} (time mean / minimum over fusing steps): "
                + ", ".join(f"{p[0]} {p[1]:.3g} / {p[2]:.3g}" for p in parts)
                + f"; closest to the paper's minimum of five: {closest[0]}"
            )
    checks = (
        Check(
            "gain.falls",
            "error falls with N",
            "ENKF (paper variant)",
            grade(falls),
            f"time-mean ||dK||_F {txt}",
            "decreases with N (Fig. B1: N = 500, 1000, 5000, 10000)",
            "time-mean error lower at each larger N",
        ),
        Check(
            "gain.large",
            "error stays large",
            "ENKF (paper variant)",
            grade([rel > 0.1]),
            f"at N={ns[-1]} the error is {100 * rel:.0f} % of ||K||_F{extra}",
            '"a minimum of five" at N = 10000',
            "time-mean error > 10 % of ||K_closed-form||_F at the largest N",
        ),
    )
    return Finding(claim, checks, fig, "gain")


#: Why our numbers can differ from the paper's, one sentence by :attr:`Check.key`, shown where a
#: check is not "reproduced". Each statement rests on a measurement in docs/paper-notes.md.
WHY = {
    "lte.rms": (
        "Where it fails it is the ENKF column, whose error is inflated by the ensemble collapse "
        "(see the ENKF checks)."
    ),
    "lte.bounds": (
        "The collapsed ENKF's own sigma is already far below its error, so LTE's few fixes "
        "barely move it."
    ),
    "enkf.starts_lower": (
        "This is the paper's set-up (Sec. V.A): the ENKF mean averages the whole initial "
        "ensemble; a failure here would be a set-up error."
    ),
    "enkf.grows": "With very few runs the initial RMS of the ENKF is itself noisy.",
    "enkf.settles": (
        "The paper's ENKF as written (perturbed observations, sample P_zz of Eqs. B1-B2, no "
        "inflation or localisation) loses spread in every scalar analysis (variance x (1 - "
        "1/(N-1)), ~800 per second in test 1), becomes overconfident and under-weights GPS and "
        "LTE, so its lateral error settles well above the EKF's; see 'The ENKF collapse' below."
    ),
    "canyon.ekf_no_delay": "The EKF's canyon and open-space errors are close at these run counts.",
    "canyon.ekf_delay": "The EKF's canyon and open-space errors are close at these run counts.",
    "canyon.enkf_delay": (
        "The ENKF's open-space error is already inflated by the ensemble collapse, which hides "
        "the canyon's effect."
    ),
    "sinusoid.up": (
        "The effect is small in our realistic city (GPS lost only in ALT-3, our own geometry: "
        "Fig. 11 gives no dimensions), below the Monte Carlo noise at small run counts."
    ),
    "sinusoid.constant": (
        "The effect is small in our realistic city (GPS lost only in ALT-3, our own geometry: "
        "Fig. 11 gives no dimensions), below the Monte Carlo noise at small run counts."
    ),
    "gain.falls": (
        "The collapsing small ensembles make both gains small later in the flight, so the "
        "time-mean error need not fall between neighbouring N."
    ),
    "gain.large": "The raw Frobenius norm mixes units; see the normalised forms beside it.",
}


def verdict_table(findings: list[Finding]) -> str:
    """The Markdown table of every check: conclusion, statement, filter, verdict."""
    lines = [
        "| conclusion | check | filter | verdict |",
        "|---|---|---|---|",
    ]
    for i, f in enumerate(findings, 1):
        for c in f.checks:
            lines.append(f"| {i} | {c.statement} | {c.filter} | {c.verdict} |")
    return "\n".join(lines)


def criteria_text() -> str:
    return (
        "A check's verdict comes from its sub-comparisons (usually one per state x_N, x_E, or "
        "one per test): **reproduced** when all hold, **partly** when some do, **not "
        "reproduced** when none does. A conclusion is reproduced (or not) when all its checks "
        "are, else partly."
    )


def render(
    findings: list[Finding],
    header: str,
    why: Mapping[str, str] | None = None,
    extra_sections: Iterable[str] = (),
) -> str:
    """report.md text: the header, the verdict table, then one section per conclusion with its
    checks (ours, the paper's, the criterion, and the reason from ``why`` (default :data:`WHY`,
    by :attr:`Check.key`) where a check is not reproduced). ``extra_sections``: Markdown
    appended at the end."""
    why = WHY if why is None else why
    out = [header, "", "## Verdicts", "", criteria_text(), "", verdict_table(findings), ""]
    for i, f in enumerate(findings, 1):
        out.append(f"## {i}. {f.claim}")
        out.append("")
        out.append(f"**Verdict: {f.verdict}.**")
        out.append("")
        for c in f.checks:
            out.append(f"- **{c.statement}** ({c.filter}): **{c.verdict}**.")
            out.append(f"  Ours: {c.ours}.")
            if c.paper:
                out.append(f"  Paper: {c.paper}.")
            if c.criterion:
                out.append(f"  Criterion: {c.criterion}.")
            if c.verdict in (PARTLY, NOT_REPRODUCED) and c.key in why:
                out.append(f"  *Why it differs:* {why[c.key]}")
        if f.figures:
            out.append("")
            out.append("Figures: " + ", ".join(f"[{p}]({p})" for p in f.figures))
        out.append("")
    out.extend(extra_sections)
    return "\n".join(out)
