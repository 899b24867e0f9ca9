"""Every branch of every verdict in urbannav.report.conclusions, on small synthetic results, and
the report's explanations attached by the finding's name."""

import numpy as np
import xarray as xr

from urbannav.report import conclusions as C
from urbannav.report import tables

STATES = ["x_N", "x_E", *[f"s{i}" for i in range(10)]]


def ds(xn_first, xn_final, xe_first=None, xe_final=None, sigma_final=1.0, n=5, mean=None):
    """A result with RMS x_N / x_E going linearly from ``first`` to ``final`` and the final
    1-sigma ``sigma_final`` (both states). ``mean`` replaces both RMS curves by a constant."""
    xe_first = xn_first if xe_first is None else xe_first
    xe_final = xn_final if xe_final is None else xe_final
    rms = np.zeros((n, 12))
    rms[:, 0] = np.linspace(xn_first, xn_final, n)
    rms[:, 1] = np.linspace(xe_first, xe_final, n)
    if mean is not None:
        rms[:, :2] = mean
    sig = np.ones((n, 12))
    sig[-1, :2] = sigma_final
    return xr.Dataset(
        {
            "rms_error": (("time", "state"), rms),
            "rms_final": (("state",), rms[-1]),
            "sigma_rms": (("time", "state"), sig),
            "nees": (("run", "time"), np.ones((5, n))),
        },
        coords={"time": np.arange(n) * 1.0, "state": STATES},
        attrs={"particles": 0},
    )


# --------------------------------------------------------------------------- the grading rule
def test_grade_has_four_branches():
    assert C.grade([True, True]) == C.REPRODUCED
    assert C.grade([True, False]) == C.PARTLY
    assert C.grade([False, False]) == C.NOT_REPRODUCED
    assert C.grade([]) == C.NOT_CHECKED


def test_combine_has_four_branches():
    assert C.combine([C.REPRODUCED, C.REPRODUCED, C.NOT_CHECKED]) == C.REPRODUCED
    assert C.combine([C.NOT_REPRODUCED, C.NOT_REPRODUCED]) == C.NOT_REPRODUCED
    assert C.combine([C.REPRODUCED, C.NOT_REPRODUCED]) == C.PARTLY
    assert C.combine([C.PARTLY, C.PARTLY]) == C.PARTLY
    assert C.combine([C.NOT_CHECKED]) == C.NOT_CHECKED
    assert C.combine([]) == C.NOT_CHECKED


def checks_of(finding):
    return {(c.key, c.filter): c for c in finding.checks}


# --------------------------------------------------------------------------- LTE (tests 1 vs 2)
def lte_res(rms1, rms2, sig1, sig2, cols=("ekf_delay",), xe2=None):
    return {
        "test1": {c: ds(1.0, rms1, sigma_final=sig1) for c in cols},
        "test2": {c: ds(1.0, rms2, xe_final=xe2, sigma_final=sig2) for c in cols},
    }


def test_lte_checks_per_filter_and_branch():
    f = C.lte_barely_changes_rms_but_shrinks_bounds
    assert f({}).verdict == C.NOT_CHECKED
    assert f({"test1": {"ekf_delay": ds(1, 1)}}).verdict == C.NOT_CHECKED  # test 2 missing
    ok = f(lte_res(1.0, 1.1, 1.0, 0.8))
    assert ok.verdict == C.REPRODUCED and ok.reproduced is True
    assert f(lte_res(1.0, 1.25, 1.0, 0.8)).verdict == C.REPRODUCED  # 25 % is still "barely"
    # RMS of both states changes by 30 %: that check fails, the bounds check holds: partly
    r = f(lte_res(1.0, 1.3, 1.0, 0.8))
    c = checks_of(r)
    assert c[("lte.rms", "EKF (delay)")].verdict == C.NOT_REPRODUCED
    assert c[("lte.bounds", "EKF (delay)")].verdict == C.REPRODUCED
    assert r.verdict == C.PARTLY and r.reproduced is False
    # only x_E changes by 30 %: the RMS check is partly
    r = f(lte_res(1.0, 1.0, 1.0, 0.8, xe2=1.3))
    assert checks_of(r)[("lte.rms", "EKF (delay)")].verdict == C.PARTLY
    # bounds not smaller: not reproduced for that check
    r = f(lte_res(1.0, 1.0, 1.0, 1.2))
    assert checks_of(r)[("lte.bounds", "EKF (delay)")].verdict == C.NOT_REPRODUCED
    # per filter: the EKF holds while the ENKF fails, and the report says which
    both = lte_res(1.0, 1.0, 1.0, 0.8, cols=("ekf_delay", "enkf_delay"))
    both["test2"]["enkf_delay"] = ds(1.0, 2.0, sigma_final=0.8)
    r = f(both)
    c = checks_of(r)
    assert c[("lte.rms", "EKF (delay)")].verdict == C.REPRODUCED
    assert c[("lte.rms", "ENKF (delay)")].verdict == C.NOT_REPRODUCED
    assert "x_N 1.00 -> 2.00 m (100 %)" in c[("lte.rms", "ENKF (delay)")].ours
    assert "x_N 0.66 -> 0.71 m (8 %)" in c[("lte.rms", "EKF (delay)")].paper  # Table 9
    assert r.verdict == C.PARTLY


# --------------------------------------------------------------------------- ENKF vs EKF
def pair(e0, ef, n0, nf):
    return {"ekf_delay": ds(e0, ef), "enkf_delay": ds(n0, nf)}


def test_enkf_checks_are_separate():
    f = C.enkf_starts_lower_then_drifts
    assert f({}).verdict == C.NOT_CHECKED
    assert f({"test5": pair(2, 1, 0.5, 1)}).verdict == C.NOT_CHECKED  # only tests 1-4 count
    good = f({"test1": pair(2.0, 1.0, 0.5, 1.2)})
    assert good.verdict == C.REPRODUCED
    # starts lower and grows, but settles at twice the EKF's: that check alone fails
    r = f({"test1": pair(2.0, 1.0, 0.03, 2.0)})
    c = {k: v.verdict for (k, _), v in checks_of(r).items()}
    assert c == {
        "enkf.starts_lower": C.REPRODUCED,
        "enkf.grows": C.REPRODUCED,
        "enkf.settles": C.NOT_REPRODUCED,
    }
    assert r.verdict == C.PARTLY
    # the paper's own ratios beside ours (Table 9: 0.67 / 0.66)
    assert "test1 x_N x1.02" in checks_of(r)[("enkf.settles", "ENKF (delay) vs EKF (delay)")].paper
    assert f({"test1": pair(2.0, 1.0, 1.0, 1.2)}).checks[0].verdict == C.NOT_REPRODUCED
    assert f({"test1": pair(2.0, 1.0, 0.9, 0.8)}).checks[1].verdict == C.NOT_REPRODUCED
    # one test settles, another does not: partly
    r = f({"test1": pair(2.0, 1.0, 0.5, 1.2), "test3": pair(2.0, 1.0, 0.5, 1.6)})
    assert r.checks[2].verdict == C.PARTLY
    # the ratio bounds are strict on both sides
    assert f({"test1": pair(2.0, 1.0, 0.5, 0.66)}).checks[2].verdict == C.NOT_REPRODUCED
    assert f({"test1": pair(2.0, 1.0, 0.5, 1.5)}).checks[2].verdict == C.NOT_REPRODUCED


# --------------------------------------------------------------------------- canyon vs open
def canyon_res(open1, open2, can3, can4, col="ekf_delay", xe_can=None):
    res = {}
    for t, v in (("test1", open1), ("test2", open2), ("test3", can3), ("test4", can4)):
        if v is not None:
            xe = xe_can if (xe_can is not None and t in ("test3", "test4")) else None
            res[t] = {col: ds(1.0, v, xe_final=xe)}
    return res


def test_canyon_checks_per_column():
    f = C.canyon_exceeds_open
    assert f({}).verdict == C.NOT_CHECKED
    assert f(canyon_res(1.0, 1.0, None, None)).verdict == C.NOT_CHECKED  # no canyon
    assert f(canyon_res(1.0, 1.2, 1.5, 2.0)).verdict == C.REPRODUCED
    assert f(canyon_res(1.0, None, None, 2.0)).verdict == C.REPRODUCED  # one of each suffices
    assert f(canyon_res(1.0, 1.6, 1.5, 2.0)).verdict == C.NOT_REPRODUCED
    assert f(canyon_res(1.0, 1.5, 1.5, 2.0)).verdict == C.NOT_REPRODUCED  # equal: no
    assert f(canyon_res(1.0, 1.2, 1.5, 2.0, xe_can=0.5)).verdict == C.PARTLY  # x_N only
    res = canyon_res(1.0, 1.0, 2.0, 2.0)
    for t, v in (("test1", 1.0), ("test3", 0.5)):
        res[t]["enkf_delay"] = ds(1.0, v)
    r = f(res)
    c = checks_of(r)
    assert c[("canyon.ekf_delay", "EKF (delay)")].verdict == C.REPRODUCED
    assert c[("canyon.enkf_delay", "ENKF (delay)")].verdict == C.NOT_REPRODUCED
    assert r.verdict == C.PARTLY


# --------------------------------------------------------------------------- sinusoids
def test_sinusoid_checks():
    f = C.descending_first_best

    def sin(up, down, const):
        return {"sinusoid up": up, "sinusoid down": down, "constant 75 m": const}

    assert f({}).verdict == C.NOT_CHECKED
    full = sin(ds(0, 0, mean=2.0), ds(0, 0, mean=1.0), ds(0, 0, mean=1.5))
    assert f(full).verdict == C.REPRODUCED
    r = f(sin(ds(0, 0, mean=2.0), ds(0, 0, mean=1.0), ds(0, 0, mean=0.9)))
    assert [c.verdict for c in r.checks] == [C.REPRODUCED, C.NOT_REPRODUCED]
    assert r.verdict == C.PARTLY
    # x_N fine, x_E not: the time mean (not the final value) of each state is compared
    down = ds(1.0, 1.0, xe_first=3.0, xe_final=0.1)  # x_E mean 1.55, final 0.1
    r = f(sin(ds(0, 0, mean=1.5), down, ds(0, 0, mean=1.5)))
    assert [c.verdict for c in r.checks] == [C.PARTLY, C.PARTLY]
    assert "x_E time-mean RMS: down 1.55" in r.checks[0].ours
    assert f(sin(ds(0, 0, mean=1), ds(0, 0, mean=2), ds(0, 0, mean=1))).verdict == C.NOT_REPRODUCED


# --------------------------------------------------------------------------- Appendix B
def test_gain_checks():
    f = C.gain_error_falls_but_stays_large
    a = np.array
    assert f({}, {}).verdict == C.NOT_CHECKED
    assert f({10: a([4.0])}, {10: a([5.0])}).verdict == C.NOT_CHECKED  # one N only
    gn = {10: a([5.0]), 100: a([5.0]), 1000: a([5.0])}
    assert f({10: a([4.0]), 100: a([2.0]), 1000: a([1.0])}, gn).verdict == C.REPRODUCED
    # falls from 10 to 100, rises to 1000: partly
    r = f({10: a([4.0]), 100: a([2.0]), 1000: a([3.0])}, gn)
    assert r.checks[0].verdict == C.PARTLY and r.checks[1].verdict == C.REPRODUCED
    assert f({10: a([1.0]), 100: a([2.0]), 1000: a([3.0])}, gn).checks[0].verdict == (
        C.NOT_REPRODUCED
    )
    # at the largest N only 10 % of the gain (not > 10 %)
    r = f({10: a([4.0]), 100: a([2.0]), 1000: a([0.5])}, gn)
    assert r.checks[1].verdict == C.NOT_REPRODUCED and "10 % of ||K||_F" in r.checks[1].ours
    # NaN steps are ignored; N are sorted
    r = f({1000: a([1.0, np.nan]), 10: a([4.0]), 100: a([2.0])}, gn)
    assert r.verdict == C.REPRODUCED and "N=10: 4, N=100: 2, N=1000: 1" in r.checks[0].ours
    # other forms of the error: the one whose minimum is nearest five is named
    forms = {"normalised": {1000: a([6.0, 4.5, 0.0])}, "vs EKF P": {1000: a([20.0, 30.0])}}
    r = f({10: a([4.0]), 1000: a([1.0, 2.0])}, {10: a([5.0]), 1000: a([5.0])}, forms)
    assert "normalised 5.25 / 4.5" in r.checks[1].ours
    assert "closest to the paper's minimum of five: normalised" in r.checks[1].ours


# --------------------------------------------------------------------------- render
def _findings():
    return [
        C.lte_barely_changes_rms_but_shrinks_bounds(lte_res(1.0, 1.0, 1.0, 0.8)),
        C.enkf_starts_lower_then_drifts({"test1": pair(2.0, 1.0, 0.03, 2.0)}),
        C.canyon_exceeds_open({}),
    ]


def test_render_has_the_verdict_table_and_reasons_only_where_different():
    fs = _findings()
    text = C.render(fs, "# Header")
    assert text.startswith("# Header\n")
    assert "| conclusion | check | filter | verdict |" in text
    assert (
        "| 2 | ENKF settles at EKF levels | ENKF (delay) vs EKF (delay) | not reproduced |" in text
    )
    assert (
        "| 2 | ENKF starts far below the EKF | ENKF (delay) vs EKF (delay) | reproduced |" in text
    )
    assert "| 3 | canyon RMS above open-space RMS | - | not checked |" in text
    assert text.count("*Why it differs:*") == 1
    assert f"*Why it differs:* {C.WHY['enkf.settles']}" in text
    assert "**Verdict: partly.**" in text and "**Verdict: reproduced.**" in text
    assert C.criteria_text() in text
    # the reasons follow the check's name, not the order of the mapping
    why = {k: f"reason of {k}" for k in reversed(list(C.WHY))}
    assert "*Why it differs:* reason of enkf.settles\n" in C.render(fs, "# H", why=why) + "\n"


def test_every_check_key_has_a_reason():
    keys = set()
    res = {
        t: {col: ds(1.0, 1.0) for col in ("ekf_no_delay", "ekf_delay", "enkf_delay")}
        for t in ("test1", "test2", "test3", "test4")
    }
    sin = {"sinusoid up": ds(1, 1), "sinusoid down": ds(1, 1), "constant 75 m": ds(1, 1)}
    a = np.array
    for f in (
        C.lte_barely_changes_rms_but_shrinks_bounds(res),
        C.enkf_starts_lower_then_drifts(res),
        C.canyon_exceeds_open(res),
        C.descending_first_best(sin),
        C.gain_error_falls_but_stays_large({1: a([1.0]), 2: a([1.0])}, {2: a([1.0])}),
    ):
        keys |= {c.key for c in f.checks}
    assert keys == set(C.WHY)


# --------------------------------------------------------------------------- tables
def test_table_rows_skip_missing_columns_and_unpublished_tests():
    res = {
        "test3": {"enkf_delay": ds(1.0, 1.234, xe_final=2.5)},
        "test5": {"ekf_delay": ds(1.0, 1.0)},
    }
    rows = tables.table_rows(res, ["test1", "test3", "test5"])
    assert [(r["test"], r["filter"]) for r in rows] == [
        ("test3", "ENKF (delay)"),
        ("test5", "EKF (delay)"),
    ]
    assert rows[0]["x_N_ours_m"] == 1.234 and rows[0]["x_N_paper_m"] == 0.74  # Table 10
    assert rows[0]["x_E_ours_m"] == 2.5 and rows[0]["x_E_paper_m"] == 1.93
    assert np.isnan(rows[1]["x_N_paper_m"])  # the paper has no test 5 table
    assert tables.to_csv([]) == ""
    md = tables.to_markdown(rows[:1], "Table 10")
    assert "| High canyon (vision-OF) | ENKF (delay) | 5 | - | 1.23 | 0.74 | 2.50 | 1.93 |" in md
