"""Every branch of every verdict in urbannav.report.conclusions, on small synthetic results, and
the report's explanations attached by the finding's name."""

import numpy as np
import pytest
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


# --------------------------------------------------------------------------- LTE (tests 1 vs 2)
def lte_res(rms1, rms2, sig1, sig2, cols=("ekf_delay",)):
    return {
        "test1": {c: ds(1.0, rms1, sigma_final=sig1) for c in cols},
        "test2": {c: ds(1.0, rms2, sigma_final=sig2) for c in cols},
    }


def test_lte_branches():
    f = C.lte_barely_changes_rms_but_shrinks_bounds
    assert f({}).reproduced is None
    assert f({"test1": {"ekf_delay": ds(1, 1)}}).reproduced is None  # test 2 missing
    # the column must be present in both tests
    assert (
        f({"test1": {"ekf_delay": ds(1, 1)}, "test2": {"enkf_delay": ds(1, 1)}}).reproduced is None
    )
    assert f(lte_res(1.0, 1.1, 1.0, 0.8)).reproduced is True
    assert f(lte_res(1.0, 1.25, 1.0, 0.8)).reproduced is True  # 25 % is still "barely"
    assert f(lte_res(1.0, 1.3, 1.0, 0.8)).reproduced is False  # RMS changes by 30 %
    assert f(lte_res(1.0, 0.7, 1.0, 0.8)).reproduced is False  # ... either way
    assert f(lte_res(1.0, 1.0, 1.0, 1.0)).reproduced is False  # sigma not smaller with LTE
    assert f(lte_res(1.0, 1.0, 1.0, 1.2)).reproduced is False
    both = lte_res(1.0, 1.0, 1.0, 0.8, cols=("ekf_delay", "enkf_delay"))
    assert f(both).reproduced is True
    both["test2"]["enkf_delay"] = ds(1.0, 2.0, sigma_final=0.8)  # one column fails: all fail
    got = f(both)
    assert got.reproduced is False and got.key == "lte"
    assert "enkf_delay x_N: RMS 1.00 -> 2.00 m (100 % change)" in got.evidence


# --------------------------------------------------------------------------- ENKF vs EKF
def pair(e0, ef, n0, nf):
    return {"ekf_delay": ds(e0, ef), "enkf_delay": ds(n0, nf)}


def test_enkf_branches():
    f = C.enkf_starts_lower_then_drifts
    assert f({}).reproduced is None
    assert f({"test1": {"ekf_delay": ds(1, 1)}}).reproduced is None  # no ENKF
    assert f({"test5": pair(2, 1, 0.5, 1)}).reproduced is None  # only tests 1-4 count
    good = pair(2.0, 1.0, 0.5, 1.2)
    assert f({"test1": good}).reproduced is True
    assert f({"test1": pair(2.0, 1.0, 1.0, 1.2)}).reproduced is False  # t=0 not below half
    assert f({"test1": pair(2.0, 1.0, 0.5, 1.5)}).reproduced is False  # final ratio 1.5
    assert f({"test1": pair(2.0, 1.0, 0.5, 0.66)}).reproduced is False  # final below EKF/1.5
    assert f({"test1": pair(2.0, 1.0, 0.9, 0.8)}).reproduced is False  # not growing
    # 75 % of the (test, state) pairs must meet all criteria: 3 of 4 does, 2 of 4 does not
    one_bad = {"ekf_delay": ds(2.0, 1.0), "enkf_delay": ds(0.5, 1.2, xe_first=1.5)}
    r = f({"test1": good, "test3": one_bad})
    assert r.reproduced is True and "3/4 pairs meet" in r.evidence
    r = f({"test1": one_bad, "test3": one_bad})
    assert r.reproduced is False and "2/4 pairs meet" in r.evidence and r.key == "enkf"


# --------------------------------------------------------------------------- canyon vs open
def canyon_res(open1, open2, can3, can4, col="ekf_delay"):
    res = {}
    for t, v in (("test1", open1), ("test2", open2), ("test3", can3), ("test4", can4)):
        if v is not None:
            res[t] = {col: ds(1.0, v)}
    return res


def test_canyon_branches():
    f = C.canyon_exceeds_open
    assert f({}).reproduced is None
    assert f(canyon_res(1.0, 1.0, None, None)).reproduced is None  # no canyon
    assert f(canyon_res(None, None, 2.0, 2.0)).reproduced is None  # no open space
    assert f(canyon_res(1.0, 1.2, 1.5, 2.0)).reproduced is True
    assert f(canyon_res(1.0, None, None, 2.0)).reproduced is True  # one of each suffices
    # the largest open-space error against the smallest canyon error
    assert f(canyon_res(1.0, 1.6, 1.5, 2.0)).reproduced is False
    assert f(canyon_res(1.0, 1.2, 2.0, 1.1)).reproduced is False
    assert f(canyon_res(1.0, 1.5, 1.5, 2.0)).reproduced is False  # equal is not "exceeds"
    # every column counts
    res = canyon_res(1.0, 1.0, 2.0, 2.0)
    for t, v in (("test1", 1.0), ("test3", 0.5)):
        res[t]["enkf_delay"] = ds(1.0, v)
    r = f(res)
    assert r.reproduced is False and r.key == "canyon"
    assert "2/4 comparisons have canyon > open" in r.evidence


# --------------------------------------------------------------------------- sinusoids
def test_sinusoid_branches():
    f = C.descending_first_best

    def sin(up, down, const):
        return {"sinusoid up": up, "sinusoid down": down, "constant 75 m": const}

    assert f({}).reproduced is None
    full = sin(ds(0, 0, mean=2.0), ds(0, 0, mean=1.0), ds(0, 0, mean=1.5))
    assert f({k: v for k, v in full.items() if k != "constant 75 m"}).reproduced is None
    assert f(full).reproduced is True
    # beats climbing-first but not constant altitude
    assert f(sin(ds(0, 0, mean=2.0), ds(0, 0, mean=1.0), ds(0, 0, mean=0.9))).reproduced is False
    # beats constant altitude but not climbing-first
    assert f(sin(ds(0, 0, mean=0.9), ds(0, 0, mean=1.0), ds(0, 0, mean=1.5))).reproduced is False
    # x_N fine, x_E not: the time mean (not the final value) of each state is compared
    down = ds(1.0, 1.0, xe_first=3.0, xe_final=0.1)  # x_E mean 1.55, final 0.1
    r = f(sin(ds(0, 0, mean=1.5), down, ds(0, 0, mean=1.5)))
    assert r.reproduced is False and r.key == "sinusoid"
    assert "x_E time-mean RMS: down 1.55" in r.evidence


# --------------------------------------------------------------------------- Appendix B
def test_gain_branches():
    f = C.gain_error_falls_but_stays_large
    a = np.array
    assert f({}, {}).reproduced is None
    assert f({10: a([4.0])}, {10: a([5.0])}).reproduced is None  # one N only
    gn = {10: a([5.0]), 100: a([5.0]), 1000: a([5.0])}
    assert f({10: a([4.0]), 100: a([2.0]), 1000: a([1.0])}, gn).reproduced is True
    # not strictly decreasing: rises at the middle N, or stays level
    assert f({10: a([4.0]), 100: a([4.5]), 1000: a([1.0])}, gn).reproduced is False
    assert f({10: a([2.0]), 100: a([2.0]), 1000: a([1.0])}, gn).reproduced is False
    # falls, but at the largest N the error is only 10 % of the gain (not > 10 %)
    r = f({10: a([4.0]), 100: a([2.0]), 1000: a([0.5])}, gn)
    assert r.reproduced is False and "10 % of ||K||_F" in r.evidence and r.key == "gain"
    # time means ignore NaN (a step without a gain), in the error and in the gain norm
    r = f({10: a([4.0, np.nan]), 100: a([np.nan, 2.0])}, {100: a([5.0, np.nan]), 10: a([1.0])})
    assert r.reproduced is True and "40 % of ||K||_F" in r.evidence
    # the order of the mapping does not matter (N are sorted)
    r = f({1000: a([1.0]), 10: a([4.0]), 100: a([2.0])}, gn)
    assert r.reproduced is True and "N=10: 4, N=100: 2, N=1000: 1" in r.evidence


# --------------------------------------------------------------------------- render
def _all_failing() -> list[C.Finding]:
    """One NOT-reproduced finding from each verdict function."""
    return [
        C.lte_barely_changes_rms_but_shrinks_bounds(lte_res(1.0, 2.0, 1.0, 0.8)),
        C.enkf_starts_lower_then_drifts({"test1": pair(2.0, 1.0, 1.9, 1.2)}),
        C.canyon_exceeds_open(canyon_res(2.0, 2.0, 1.0, 1.0)),
        C.descending_first_best(
            {
                "sinusoid up": ds(0, 0, mean=1.0),
                "sinusoid down": ds(0, 0, mean=2.0),
                "constant 75 m": ds(0, 0, mean=1.0),
            }
        ),
        C.gain_error_falls_but_stays_large({10: np.array([1.0]), 20: np.array([2.0])}, {20: [5]}),
    ]


def _sections(text: str) -> dict[str, str]:
    """report.md split by finding: claim -> the section's text."""
    out = {}
    for part in text.split("\n## ")[1:]:
        claim, _, body = part.partition("\n")
        out[claim] = body
    return out


def test_every_verdict_has_its_own_explanation():
    findings = _all_failing()
    assert all(f.reproduced is False for f in findings)
    assert sorted(f.key for f in findings) == sorted(C.WHY)  # one explanation each, no spare
    secs = _sections(C.render(findings, "# H"))
    assert len(secs) == 5
    for f in findings:
        assert f"*Why it differs:* {C.WHY[f.key]}" in secs[f.claim], f.key
        others = [v for k, v in C.WHY.items() if k != f.key]
        assert not any(o in secs[f.claim] for o in others), f.key


@pytest.mark.parametrize("order", ["reversed", "rotated"])
def test_explanations_follow_the_name_not_the_order(order):
    findings = _all_failing()
    keys = [f.key for f in findings]
    if order == "reversed":
        why_keys, fs = keys[::-1], findings
    else:  # both the mapping and the findings in other orders
        why_keys, fs = keys[2:] + keys[:2], findings[::-1]
    why = {k: f"explanation of {k}" for k in why_keys}
    secs = _sections(C.render(fs, "# H", why=why))
    for f in fs:
        assert f"*Why it differs:* explanation of {f.key}\n" in secs[f.claim]
        assert secs[f.claim].count("*Why it differs:*") == 1


def test_render_shows_explanations_only_for_failures_with_one():
    ok = C.lte_barely_changes_rms_but_shrinks_bounds(lte_res(1.0, 1.0, 1.0, 0.8))
    none = C.canyon_exceeds_open({})
    bad = C.enkf_starts_lower_then_drifts({"test1": pair(2.0, 1.0, 1.9, 1.2)})
    assert (ok.reproduced, none.reproduced, bad.reproduced) == (True, None, False)
    text = C.render([ok, none, bad], "# Header", why={"lte": "L", "canyon": "C"})
    secs = _sections(text)
    assert text.startswith("# Header\n")
    assert "**Verdict: reproduced.**" in secs[ok.claim] and "Why" not in secs[ok.claim]
    assert "**Verdict: not checked.**" in secs[none.claim] and "Why" not in secs[none.claim]
    # a failure whose name has no explanation gets none (not a neighbour's)
    assert "**Verdict: NOT reproduced.**" in secs[bad.claim] and "Why" not in secs[bad.claim]
    assert "Figures: [fig12_open_space.png](fig12_open_space.png)" in secs[bad.claim]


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
