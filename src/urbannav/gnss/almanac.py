"""Constellations and almanacs (set-up, NumPy): the nominal GPS and Galileo constellations,
YUMA and SEM almanac files.

An :class:`Almanac` holds the IS-GPS-200 almanac parameters of ``ns`` satellites as arrays
(SI units: radians, seconds, metres), with the full GPS week of its reference time ``toa``.
:func:`urbannav.gnss.orbits.orbit_set` turns it into JAX arrays at a scenario epoch.

Nominal constellations
----------------------
- GPS: the 24-slot baseline of the SPS Performance Standard (``data/gps_sps_24slot.csv``,
  source in the file): circular (e = 0), i = 55 deg, a = 26,559.7 km, RAAN and argument of
  latitude per slot at 1993-07-01T00:00:00 UTC with Greenwich hour angle 279.060 deg.
  At an epoch t the slot's argument of latitude is ``u0 + n (t - t0)`` with
  ``n = sqrt(mu / a^3)``, its node fixed in inertial space (no precession: the nominal
  pattern, not a prediction of the real satellites: bring a YUMA/SEM almanac for those), and
  Greenwich turns by ``omega_E (t - t0)``. PRNs 1-24 in slot order A1..F4.
- Galileo: the Walker 24/3/1 pattern (i = 56 deg, a = 29,599.8 km; Galileo OS SDD): 3 planes
  with right ascensions 77.632, 197.632, 317.632 deg (MODELS.md section 3), 8 slots per plane
  45 deg apart, adjacent planes phased by F 360/T = 15 deg. Taking those right ascensions at
  the GPS reference epoch above, and slot 1 of plane 1 at argument of latitude 0, is this
  package's choice (the Galileo document's own epoch is not modelled). PRNs 1-24 with
  ``system = 1``.

Almanac at an epoch: ``toa`` = the epoch, ``M0 = u(t)`` (e = 0, omega = 0),
``Omega0 = RAAN - GHA(t) + omega_E toa`` so that IS-GPS-200's
``Omega_k = Omega0 + (Omegadot - omega_E) t_k - omega_E toa`` is the node's Earth-fixed
longitude ``RAAN - GHA`` at ``t_k = 0``.

Files
-----
- YUMA (the U.S. Coast Guard NAVCEN text format): blocks of ``Label: value`` lines,
  angles in radians; inclination is the full inclination; week is modulo 1024.
- SEM (ICD-GPS-240): a header ``n name`` / ``week toa``, then per satellite PRN, SVN, URA,
  ``e di Omegadot``, ``sqrtA Omega0 omega``, ``M0 af0 af1``, health, configuration; angles in
  semicircles, ``i = 0.30 semicircles + di``.
A malformed file raises :class:`~urbannav.errors.InputError` naming the file, the line and the
field.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from urbannav.errors import InputError
from urbannav.gnss.frames import (
    DEFAULT_EPOCH,
    MU_GAL_M3PS2,
    MU_GPS_M3PS2,
    OMEGA_E_RADPS,
    SECONDS_PER_WEEK,
    gps_week_tow,
    utc_to_gps_seconds,
)

DATA_DIR = Path(__file__).parent / "data"
GPS_SLOTS_FILE = DATA_DIR / "gps_sps_24slot.csv"
EXAMPLE_YUMA = DATA_DIR / "gps_nominal_2024-06-01.yuma"

GPS, GALILEO = 0, 1
SYSTEM_NAMES = {GPS: "GPS", GALILEO: "Galileo"}

GPS_A_M = 26_559_700.0
GPS_I_DEG = 55.0
GAL_A_M = 29_599_800.0
GAL_I_DEG = 56.0
GAL_RAAN_DEG = (77.632, 197.632, 317.632)
REF_EPOCH_UTC = "1993-07-01T00:00:00Z"
REF_GHA_DEG = 279.060
#: An almanac further than this from the epoch is refused (``check_epoch``).
MAX_AGE_S = 26 * SECONDS_PER_WEEK


class Almanac(NamedTuple):
    """Almanac parameters of ``ns`` satellites (NumPy arrays ``(ns,)``, SI units)."""

    system: np.ndarray  # int: 0 GPS, 1 Galileo
    prn: np.ndarray  # int
    health: np.ndarray  # int, 0 = healthy
    e: np.ndarray
    toa_s: np.ndarray  # seconds of week of the reference time
    week: np.ndarray  # full week number of toa
    i0_rad: np.ndarray
    omegadot_radps: np.ndarray
    sqrt_a_sqrtm: np.ndarray
    omega0_rad: np.ndarray  # longitude of ascending node at the start of week (IS-GPS-200)
    argp_rad: np.ndarray  # argument of perigee
    m0_rad: np.ndarray
    af0_s: np.ndarray
    af1_sps: np.ndarray
    mu_m3ps2: np.ndarray

    @property
    def n_sats(self) -> int:
        return int(self.prn.shape[0])

    def names(self) -> list[str]:
        return [
            f"{'G' if s == GPS else 'E'}{int(p):02d}"
            for s, p in zip(self.system, self.prn, strict=True)
        ]


def _almanac(**cols) -> Almanac:
    n = len(cols["prn"])
    ints = {"system", "prn", "health", "week"}
    out = {}
    for name in Almanac._fields:
        v = np.asarray(cols[name], dtype=np.int64 if name in ints else float)
        out[name] = np.broadcast_to(v, (n,)).copy()
    return Almanac(**out)


def combine(*alms: Almanac) -> Almanac:
    """Several almanacs as one (satellites concatenated in order)."""
    return Almanac(*[np.concatenate([getattr(a, f) for a in alms]) for f in Almanac._fields])


def read_gps_slots(path: str | Path = GPS_SLOTS_FILE) -> np.ndarray:
    """The slot table ``(24, 2)`` [RAAN deg, argument of latitude deg] in file order."""
    rows = []
    with open(path, newline="") as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    for i, row in enumerate(csv.DictReader(lines)):
        try:
            rows.append((float(row["raan_deg"]), float(row["arg_lat_deg"])))
        except (KeyError, TypeError, ValueError):
            raise InputError(
                "bad slot row", file=str(path), field=f"row {i + 1}", value=row
            ) from None
    return np.array(rows)


def _circular(epoch, raan_deg, u0_deg, a_m, i_deg, mu, system) -> Almanac:
    """Circular orbits given RAAN and argument of latitude at the reference epoch."""
    t = utc_to_gps_seconds(epoch)
    t0 = utc_to_gps_seconds(REF_EPOCH_UTC)
    dt = t - t0
    n = math.sqrt(mu / a_m**3)
    week, tow = gps_week_tow(t)
    u = np.deg2rad(np.asarray(u0_deg)) + n * dt
    gha = math.radians(REF_GHA_DEG) + OMEGA_E_RADPS * dt
    omega0 = np.deg2rad(np.asarray(raan_deg)) - gha + OMEGA_E_RADPS * tow
    wrap = lambda x: (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    ns = len(u)
    return _almanac(
        system=system, prn=np.arange(1, ns + 1), health=0, e=0.0, toa_s=tow, week=week,
        i0_rad=math.radians(i_deg), omegadot_radps=0.0, sqrt_a_sqrtm=math.sqrt(a_m),
        omega0_rad=wrap(omega0), argp_rad=0.0, m0_rad=wrap(u), af0_s=0.0, af1_sps=0.0,
        mu_m3ps2=mu,
    )  # fmt: skip


def nominal_gps(epoch=DEFAULT_EPOCH) -> Almanac:
    """The GPS 24-slot baseline constellation as an almanac at ``epoch`` (module doc)."""
    slots = read_gps_slots()
    return _circular(epoch, slots[:, 0], slots[:, 1], GPS_A_M, GPS_I_DEG, MU_GPS_M3PS2, GPS)


def nominal_galileo(epoch=DEFAULT_EPOCH) -> Almanac:
    """Galileo's nominal Walker 24/3/1 constellation as an almanac at ``epoch`` (module doc)."""
    k, j = np.meshgrid(np.arange(3), np.arange(8), indexing="ij")
    raan = np.asarray(GAL_RAAN_DEG)[k].ravel()
    u0 = (45.0 * j + 15.0 * k).ravel()
    return _circular(epoch, raan, u0, GAL_A_M, GAL_I_DEG, MU_GAL_M3PS2, GALILEO)


def constellation(name: str, epoch=DEFAULT_EPOCH) -> Almanac:
    """``"gps"``, ``"galileo"`` or ``"gps+galileo"`` nominal constellations at ``epoch``."""
    parts = {"gps": nominal_gps, "galileo": nominal_galileo}
    names = [p.strip().lower() for p in str(name).split("+")]
    bad = [p for p in names if p not in parts]
    if bad or not names:
        raise InputError(
            "unknown constellation (known: gps, galileo, gps+galileo)",
            field="constellation",
            value=name,
        )
    return combine(*[parts[p](epoch) for p in names])


def resolve_week(week: int, near_week: int) -> int:
    """Full week from a week number modulo 1024 (or already full when >= 1024): the one
    nearest ``near_week``."""
    if week >= 1024:
        return int(week)
    k = round((near_week - week) / 1024.0)
    return int(week + 1024 * max(k, 0))


def check_epoch(alm: Almanac, t_gps_s: float, *, file: str = "", max_age_s: float = MAX_AGE_S):
    """InputError when the epoch is more than ``max_age_s`` from any satellite's ``toa``."""
    toa = alm.week * SECONDS_PER_WEEK + alm.toa_s
    age = np.abs(t_gps_s - toa)
    if age.size and float(age.max()) > max_age_s:
        i = int(np.argmax(age))
        raise InputError(
            f"epoch is {age[i] / 86400:.0f} days from the almanac's reference time "
            f"(at most {max_age_s / 86400:.0f}): use an almanac near the epoch",
            field="epoch", file=file, value=f"week {int(alm.week[i])} toa {alm.toa_s[i]:.0f}",
        )  # fmt: skip


# -------------------------------------------------------------------------------------- YUMA
_YUMA_FIELDS = (
    ("id", "prn", int),
    ("health", "health", int),
    ("eccentricity", "e", float),
    ("time of applicability", "toa_s", float),
    ("orbital inclination", "i0_rad", float),
    ("rate of right ascen", "omegadot_radps", float),
    ("sqrt(a)", "sqrt_a_sqrtm", float),
    ("right ascen at week", "omega0_rad", float),
    ("argument of perigee", "argp_rad", float),
    ("mean anom", "m0_rad", float),
    ("af0", "af0_s", float),
    ("af1", "af1_sps", float),
    ("week", "week", int),
)


def _number(text: str, kind, *, file: str, line: int, field: str):
    try:
        v = kind(float(text)) if kind is int else float(text)
    except ValueError:
        raise InputError(
            "not a number", file=file, field=f"line {line}: {field}", value=text
        ) from None
    if not math.isfinite(v):
        raise InputError("must be finite", file=file, field=f"line {line}: {field}", value=text)
    return v


def _check_ranges(rec: dict, *, file: str, line: int):
    checks = (
        ("e", 0.0 <= rec["e"] < 0.5, "eccentricity must be in [0, 0.5)"),
        ("sqrt_a_sqrtm", 2000.0 <= rec["sqrt_a_sqrtm"] <= 10000.0,
         "sqrt(A) must be in [2000, 10000] m^0.5"),
        ("toa_s", 0.0 <= rec["toa_s"] < SECONDS_PER_WEEK, "toa must be in [0, 604800) s"),
        ("i0_rad", 0.0 <= rec["i0_rad"] <= math.pi, "inclination must be in [0, pi] rad"),
        ("week", rec["week"] >= 0, "week must be >= 0"),
        ("prn", 1 <= rec["prn"] <= 63, "PRN must be in 1..63"),
    )  # fmt: skip
    for field, ok, msg in checks:
        if not ok:
            raise InputError(msg, file=file, field=f"line {line}: {field}", value=rec[field])


def read_yuma(path: str | Path, *, near_week: int | None = None) -> Almanac:
    """A YUMA almanac file (module doc); weeks modulo 1024 are resolved to the full week nearest
    ``near_week`` (default: the week of :data:`DEFAULT_EPOCH`)."""
    p = Path(path)
    file = str(path)
    if not p.is_file():
        raise InputError("file not found", file=file)
    try:
        lines = p.read_text().splitlines()
    except UnicodeDecodeError:
        raise InputError("not a text file", file=file) from None
    if near_week is None:
        near_week = gps_week_tow(utc_to_gps_seconds(DEFAULT_EPOCH))[0]
    records, cur, start = [], None, 0
    for ln, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("*"):
            if cur is not None:
                records.append((start, cur))
            cur, start = {}, ln
            continue
        if cur is None:
            raise InputError(
                "expected a '******** Week ... almanac for PRN-xx' header",
                file=file,
                field=f"line {ln}",
                value=s[:40],
            )
        if ":" not in s:
            raise InputError("expected 'Label: value'", file=file, field=f"line {ln}", value=s)
        label, value = (x.strip() for x in s.split(":", 1))
        low = label.lower()
        for key, name, kind in _YUMA_FIELDS:
            if low.startswith(key):
                if name in cur:
                    raise InputError(
                        "field given twice", file=file, field=f"line {ln}: {label}", value=value
                    )
                cur[name] = (_number(value, kind, file=file, line=ln, field=label), ln)
                break
        else:
            raise InputError(
                "unknown YUMA field", file=file, field=f"line {ln}: {label}", value=value
            )
    if cur is not None:
        records.append((start, cur))
    if not records:
        raise InputError("no almanac records", file=file)
    cols = {name: [] for name in Almanac._fields}
    for start, rec in records:
        missing = [lbl for key, name, _ in _YUMA_FIELDS if name not in rec for lbl in [key]]
        if missing:
            raise InputError("record lacks a field", file=file, field=f"line {start}: {missing[0]}")
        vals = {k: v for k, (v, _) in rec.items()}
        _check_ranges(vals, file=file, line=start)
        vals["week"] = resolve_week(int(vals["week"]), near_week)
        for name in Almanac._fields:
            if name in vals:
                cols[name].append(vals[name])
        cols["system"].append(GPS)
        cols["mu_m3ps2"].append(MU_GPS_M3PS2)
    return _almanac(**cols)


def write_yuma(alm: Almanac, path: str | Path, *, header: str = "") -> None:
    """Write ``alm`` as a YUMA file (week modulo 1024 as the format has it)."""
    out = [header.rstrip() + "\n"] if header else []
    for k in range(alm.n_sats):
        w = int(alm.week[k]) % 1024
        out.append(
            f"******** Week {w} almanac for PRN-{int(alm.prn[k]):02d} ********\n"
            f"ID:                         {int(alm.prn[k]):02d}\n"
            f"Health:                     {int(alm.health[k]):03d}\n"
            f"Eccentricity:               {alm.e[k]:.10E}\n"
            f"Time of Applicability(s):  {alm.toa_s[k]:.4f}\n"
            f"Orbital Inclination(rad):   {alm.i0_rad[k]:.10f}\n"
            f"Rate of Right Ascen(r/s):  {alm.omegadot_radps[k]:.10E}\n"
            f"SQRT(A)  (m 1/2):           {alm.sqrt_a_sqrtm[k]:.6f}\n"
            f"Right Ascen at Week(rad):  {alm.omega0_rad[k]:.10E}\n"
            f"Argument of Perigee(rad):   {alm.argp_rad[k]:.9f}\n"
            f"Mean Anom(rad):             {alm.m0_rad[k]:.10E}\n"
            f"Af0(s):                     {alm.af0_s[k]:.10E}\n"
            f"Af1(s/s):                   {alm.af1_sps[k]:.10E}\n"
            f"week:                        {w}\n\n"
        )
    Path(path).write_text("".join(out))


# --------------------------------------------------------------------------------------- SEM
def read_sem(path: str | Path, *, near_week: int | None = None) -> Almanac:
    """A SEM almanac file (module doc; ICD-GPS-240 layout, angles in semicircles)."""
    p = Path(path)
    file = str(path)
    if not p.is_file():
        raise InputError("file not found", file=file)
    lines = [(i, ln.split()) for i, ln in enumerate(p.read_text().splitlines(), start=1)]
    lines = [(i, t) for i, t in lines if t]
    if near_week is None:
        near_week = gps_week_tow(utc_to_gps_seconds(DEFAULT_EPOCH))[0]
    pos = 0

    def take(n: int, what: str):
        nonlocal pos
        if pos >= len(lines):
            raise InputError("file ends early", file=file, field=what)
        i, toks = lines[pos]
        pos += 1
        if len(toks) < n:
            raise InputError(
                f"expected {n} values", file=file, field=f"line {i}: {what}", value=" ".join(toks)
            )
        return i, toks

    i, toks = take(1, "number of records")
    n_rec = int(_number(toks[0], int, file=file, line=i, field="number of records"))
    i, toks = take(2, "week toa")
    week = int(_number(toks[0], int, file=file, line=i, field="week"))
    toa = _number(toks[1], float, file=file, line=i, field="toa")
    cols = {name: [] for name in Almanac._fields}
    sc = math.pi
    for _ in range(n_rec):
        i0, t = take(1, "PRN")
        rec = {"prn": int(_number(t[0], int, file=file, line=i0, field="PRN"))}
        take(1, "SVN")
        take(1, "URA")
        i, t = take(3, "e di Omegadot")
        rec["e"] = _number(t[0], float, file=file, line=i, field="e")
        rec["i0_rad"] = (0.30 + _number(t[1], float, file=file, line=i, field="di")) * sc
        rec["omegadot_radps"] = _number(t[2], float, file=file, line=i, field="Omegadot") * sc
        i, t = take(3, "sqrtA Omega0 omega")
        rec["sqrt_a_sqrtm"] = _number(t[0], float, file=file, line=i, field="sqrtA")
        rec["omega0_rad"] = _number(t[1], float, file=file, line=i, field="Omega0") * sc
        rec["argp_rad"] = _number(t[2], float, file=file, line=i, field="omega") * sc
        i, t = take(3, "M0 af0 af1")
        rec["m0_rad"] = _number(t[0], float, file=file, line=i, field="M0") * sc
        rec["af0_s"] = _number(t[1], float, file=file, line=i, field="af0")
        rec["af1_sps"] = _number(t[2], float, file=file, line=i, field="af1")
        i, t = take(1, "health")
        rec["health"] = int(_number(t[0], int, file=file, line=i, field="health"))
        take(1, "configuration")
        rec["toa_s"], rec["week"] = toa, week
        _check_ranges(rec, file=file, line=i0)
        rec["week"] = resolve_week(week, near_week)
        rec["system"], rec["mu_m3ps2"] = GPS, MU_GPS_M3PS2
        for name in Almanac._fields:
            cols[name].append(rec[name])
    if n_rec < 1:
        raise InputError("no almanac records", file=file, field="number of records", value=n_rec)
    return _almanac(**cols)


def read_almanac(path: str | Path, *, near_week: int | None = None) -> Almanac:
    """YUMA (``.alm``, ``.yuma``, ``.txt``) or SEM (``.al3``, ``.sem``) by the file's suffix."""
    suffix = Path(path).suffix.lower()
    if suffix in (".al3", ".sem"):
        return read_sem(path, near_week=near_week)
    return read_yuma(path, near_week=near_week)
