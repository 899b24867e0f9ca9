"""Tables 9 and 10 of the paper beside ours: RMS x_N and x_E at t = 20 s per environment and filter."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping

import xarray as xr

from urbannav.report.published import (
    COLUMN_TITLES,
    COMPARED_WITH,
    ENVIRONMENT_TITLES,
    PUBLISHED_RMS,
)


def final_rms(ds: xr.Dataset) -> tuple[float, float]:
    """(x_N, x_E) RMS error over runs at the last recorded time."""
    fin = ds["rms_final"]
    return float(fin.sel(state="x_N")), float(fin.sel(state="x_E"))


def table_rows(
    results: Mapping[str, Mapping[str, xr.Dataset]],
    tests: list[str],
    columns: list[str] | None = None,
) -> list[dict]:
    """One row per (test, column): ours and the paper's values (``results[test][column]``).
    ``columns``: which, in order (default: every known column, the paper's first). A bracket
    column (not in the paper) is put beside the paper column it is compared with
    (:data:`~urbannav.report.published.COMPARED_WITH`)."""
    rows = []
    for t in tests:
        for col in COLUMN_TITLES if columns is None else columns:
            if col not in results.get(t, {}):
                continue
            ds = results[t][col]
            xn, xe = final_rms(ds)
            ref = COMPARED_WITH.get(col, col)
            pub = PUBLISHED_RMS.get(t, {}).get(ref, (float("nan"), float("nan")))
            rows.append(
                {
                    "test": t,
                    "environment": ENVIRONMENT_TITLES[t],
                    "filter": COLUMN_TITLES[col],
                    "runs": int(ds.sizes["run"]),
                    "particles": int(ds.attrs.get("particles", 0)),
                    "x_N_ours_m": round(xn, 3),
                    "x_N_paper_m": pub[0],
                    "x_E_ours_m": round(xe, 3),
                    "x_E_paper_m": pub[1],
                    "x_N_ratio": round(xn / pub[0], 3) if pub[0] == pub[0] else float("nan"),
                    "x_E_ratio": round(xe / pub[1], 3) if pub[1] == pub[1] else float("nan"),
                    "paper_column": COLUMN_TITLES[ref] if ref in PUBLISHED_RMS.get(t, {}) else "",
                }
            )
    return rows


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return buf.getvalue()


def to_markdown(rows: list[dict], title: str) -> str:
    lines = [f"# {title}", ""]
    lines.append(
        "| environment | filter | runs | particles | x_N ours (m) | x_N paper (m) "
        "| x_E ours (m) | x_E paper (m) |"
    )
    lines.append("|---|---|---|---|---|---|---|---|")
    for r in rows:
        lines.append(
            f"| {r['environment']} | {r['filter']} | {r['runs']} | {r['particles'] or '-'} "
            f"| {r['x_N_ours_m']:.2f} | {r['x_N_paper_m']:.2f} | {r['x_E_ours_m']:.2f} "
            f"| {r['x_E_paper_m']:.2f} |"
        )
    return "\n".join(lines) + "\n"
