"""The answer of the IMU-grade study (``studies/imu_grade.toml``) for docs/ins.md.

    python studies/imu_grade_answer.py results/imu_grade

Prints, per estimator, aiding, IMU part and outage: the horizontal RMS error over the runs at
the end of the outage (per run the first record whose true ``x_N`` is past the canyon's end,
where the table GPS is back) with its Monte Carlo standard error, the filter's mean horizontal
1-sigma there, the median over runs of the time-mean NEES (12 states) in the canyon, the
fraction of runs that stayed in the street (true lateral offset within the walls less half the
span, above the ground) and the runs that never reached the exit; beside the INS rows the free-inertial drift of the part's 1-sigma bias over the
outage, ``1/2 b_a t^2`` (accelerometer turn-on and in-run bias) and ``g b_g t^3 / 6`` (gyro),
which the INS beats by what it estimated of the biases before the canyon and by its aiding;
then, per part and aiding, the longest canyon (metres at 30 m/s) the INS flies within 5 m and
10 m horizontal RMS (log-log interpolation between the study's outages).

Standard error of an RMS over ``n`` runs: ``sd(e^2) / (2 RMS sqrt(n))`` (delta method).
"""

from __future__ import annotations

import argparse
import math
import warnings

import numpy as np
from scipy.stats import chi2

from urbannav.ins.imu_catalogue import resolve_imu
from urbannav.sweeps import open_result

G = 9.81
SPEED_MPS = 30.0


#: the canyon's first building row (imu_grade_base.toml, city.params.start_n_m) and half
#: the street's width less half the Aerosonde's 2.9 m span: a wider true lateral offset
#: touches a wall
CANYON_START_M = 300.0
WALL_CLEARANCE_M = 10.0 - 1.45


def _per_run(pt, length_m):
    """Per run: the record index where the true ``x_N`` first passes the canyon's exit (-1 if
    never), whether the aircraft stayed in the street through the canyon (``|x_E| <`` the
    clearance and above the ground while ``x_N`` is inside it), and the time-mean NEES over
    the canyon."""
    truth = pt["truth"].values
    nees = pt["nees"].values
    x_n, x_e, h = truth[..., 0], truth[..., 1], truth[..., 2]
    exit_m = CANYON_START_M + length_m
    j_exit, stayed, nees_c = [], [], []
    for r in range(truth.shape[0]):
        past = np.flatnonzero(x_n[r] >= exit_m)
        j = int(past[0]) if past.size else -1
        inside = (x_n[r] >= CANYON_START_M) & (x_n[r] < exit_m)
        if j >= 0:
            inside[j + 1 :] = False
        ok = bool(np.all(np.abs(x_e[r][inside]) < WALL_CLEARANCE_M) and np.all(h[r][inside] > 0))
        j_exit.append(j)
        stayed.append(ok and j >= 0)
        nees_c.append(float(np.mean(nees[r][inside])) if inside.any() else np.nan)
    return np.asarray(j_exit), np.asarray(stayed), np.asarray(nees_c)


def _rms_se(e2: np.ndarray) -> tuple[float, float]:
    n = e2.size
    rms = math.sqrt(float(np.mean(e2)))
    se = float(np.std(e2, ddof=1)) / (2 * rms * math.sqrt(n)) if rms > 0 else 0.0
    return rms, se


def _drift(part: str, t_s: float) -> tuple[float, float]:
    """Free-inertial horizontal drift (m, 1-sigma per axis) over ``t_s`` of a constant
    accelerometer bias and of a constant gyro bias of the part's turn-on plus in-run sigma."""
    s = resolve_imu(part=part)
    ba = math.hypot(s.accel_turn_on_bias_mps2[0], s.accel_bias_instability_mps2[0])
    bg = math.hypot(s.gyro_turn_on_bias_rps[0], s.gyro_bias_instability_rps[0])
    return 0.5 * ba * t_s**2, G * bg * t_s**3 / 6.0


def _interp_length(lengths, rms, limit) -> str:
    """The canyon length at which the RMS reaches ``limit`` (log-log between the points)."""
    lengths, rms = np.asarray(lengths, float), np.asarray(rms, float)
    rms = np.where(np.isfinite(rms), rms, np.inf)  # no run reached the exit: beyond any limit
    if np.all(rms <= limit):
        return f"> {lengths[-1]:.0f} m"
    if rms[0] > limit:
        return f"< {lengths[0]:.0f} m"
    i = int(np.flatnonzero(rms > limit)[0])
    x0, x1 = math.log(lengths[i - 1]), math.log(lengths[i])
    if not math.isfinite(rms[i]):
        return f"{lengths[i - 1]:.0f}-{lengths[i]:.0f} m"
    y0, y1 = math.log(rms[i - 1]), math.log(rms[i])
    x = x0 + (math.log(limit) - y0) * (x1 - x0) / (y1 - y0)
    return f"{math.exp(x):.0f} m"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("result")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=RuntimeWarning)  # NaN of points without runs
    ds = open_result(args.result)
    ds = ds.load()
    parts = list(ds.part.values)
    outages = list(ds.outage.values)
    lengths = [float(v) for v in ds["outage__city_params_block_length_m"].values]
    runs = ds.sizes["run"]
    lo, hi = (chi2.ppf(q, runs * 12) / runs for q in (0.025, 0.975))
    print(
        f"{runs} runs per point; NEES 95 % band of the run mean (12 states): [{lo:.1f}, {hi:.1f}]"
    )
    summary: dict = {}
    for est in ds.estimator.values:
        for aid in ds.aiding.values:
            print(f"\n### {est}, aiding: {aid}\n")
            print("| part | outage | canyon | h RMS at exit (m) | filter 1-sigma (m) | NEES in "
                  "canyon (median run) | stayed in the street | never reached the exit | "
                  "drift 1/2 b_a t^2 (m) | drift g b_g t^3/6 (m) |")  # fmt: skip
            print("|---|---|---|---|---|---|---|---|---|---|")
            for p in parts:
                part_name = ds.sel(part=p)["part__sensors_imu6_part"].values.item()
                for o, L in zip(outages, lengths, strict=True):
                    sel = dict(part=p, outage=o, estimator=est, aiding=aid)
                    pt = ds.sel(sel)
                    j_exit, stayed, nees_c = _per_run(pt, L)
                    reached = j_exit >= 0
                    runs_idx = np.flatnonzero(reached)
                    e = pt["truth"].values - pt["estimate"].values
                    sd = pt["std"].values
                    jj = j_exit[reached]
                    e2 = e[runs_idx, jj, 0] ** 2 + e[runs_idx, jj, 1] ** 2
                    rms, se = _rms_se(e2) if e2.size > 1 else (math.nan, math.nan)
                    sig = float(
                        np.sqrt(np.mean(sd[runs_idx, jj, 0] ** 2 + sd[runs_idx, jj, 1] ** 2))
                    )
                    t_out = L / SPEED_MPS
                    da, dg = _drift(part_name, t_out)
                    summary[(est, aid, p, o)] = (rms, float(np.mean(stayed)))
                    print(f"| {p} | {o} | {L:.0f} m | {rms:.2f} +- {se:.2f} | {sig:.2f} | "
                          f"{np.nanmedian(nees_c):.1f} | {np.mean(stayed):.2f} | "
                          f"{int((~reached).sum())} | {da:.1f} | {dg:.1f} |")  # fmt: skip
    print("\n### The longest canyon the INS flies within 5 m and 10 m (horizontal RMS at exit)\n")
    print(
        "| part | aiding | within 5 m | within 10 m | runs that stayed in the street, by outage |"
    )
    print("|---|---|---|---|---|")
    ins = [e for e in ds.estimator.values if str(e).startswith("INS")]
    for est in ins:
        for p in parts:
            for aid in ds.aiding.values:
                r = [summary[(est, aid, p, o)][0] for o in outages]
                st = ", ".join(f"{summary[(est, aid, p, o)][1]:.2f}" for o in outages)
                print(f"| {p} | {aid} | {_interp_length(lengths, r, 5.0)} | "
                      f"{_interp_length(lengths, r, 10.0)} | {st} |")  # fmt: skip


if __name__ == "__main__":
    main()
