"""A user's orbit file behind ``[sensors.<name>] almanac`` (set-up, NumPy; issue 33): a YUMA
or SEM almanac, or a RINEX 2/3 navigation file of broadcast ephemerides (GPS and Galileo),
turned into the :class:`~urbannav.gnss.orbits.OrbitSet` at the scenario epoch that the jitted
step propagates (:func:`urbannav.gnss.orbits.sat_ecef`, one propagation for both kinds).

Kind (:func:`is_rinex`): by the content first, a RINEX file's first line ends with the label
``RINEX VERSION / TYPE`` (columns 61-80; also read through gzip); a file without it whose
suffix is a RINEX navigation one (``.rnx``, ``.nav``, ``.YYn``, ``.YYl``, ``.YYp``, ``.YYg``,
optionally ``.gz``) is read as RINEX too, so that a damaged header is reported as such; any
other file is an almanac (:func:`urbannav.gnss.almanac.read_almanac`, by its suffix).

Record selection (:func:`select_at_epoch`), per satellite ``(system, PRN)``: among its
HEALTHY records (``health == 0``), the one whose ``toe`` is nearest the scenario epoch (ties:
the later, :func:`urbannav.gnss.ephemeris.select_records`); a satellite whose nearest healthy
``toe`` is more than :data:`MAX_EPH_AGE_S` (4 h) from the epoch, or with no healthy record,
is dropped (a broadcast ephemeris is fitted over 4 h around ``toe``, IS-GPS-200 20.3.4.4;
Galileo's validity is similar). No satellite left: :class:`~urbannav.errors.InputError`.
The selected record then serves the whole run (its accuracy degrades for a run of hours past
the fit interval; the simulation uses the same orbit on both sides, so only the geometry is
affected). Galileo's system time is taken as GPS time (the GST-GPST offset, a few ns, is
ignored; RINEX 3's Galileo week is aligned with the GPS week).
"""

from __future__ import annotations

import gzip
import re
from pathlib import Path

import numpy as np

from urbannav.errors import InputError
from urbannav.gnss.almanac import DATA_DIR, read_almanac
from urbannav.gnss.ephemeris import Ephemeris, select_records
from urbannav.gnss.frames import gps_week_tow
from urbannav.gnss.orbits import OrbitSet, ephemeris_orbit_set, orbit_set
from urbannav.gnss.rinex import read_rinex_nav

#: a broadcast record is used at most this far (s) from its toe (module doc)
MAX_EPH_AGE_S = 4 * 3600.0
#: 62 GPS broadcast records (toe 02:00 and 04:00 GPST, 2015-10-07; one unhealthy) of the IGS
#: file brdc2800.15n, RINEX 2.10 (an excerpt of georinex's test file; header COMMENT lines)
EXAMPLE_RINEX = DATA_DIR / "brdc2800_0204.15n"
_RINEX_SUFFIX = re.compile(r"\.(rnx|nav|\d\d[nlpg])(\.gz)?$", re.IGNORECASE)
_LABEL = "RINEX VERSION / TYPE"


def is_rinex(path) -> bool:
    """Whether ``path`` is read as a RINEX navigation file (module doc: content, then suffix)."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            head = fh.read(4096)
        if head[:2] == b"\x1f\x8b":
            with gzip.open(p, "rb") as fh:
                head = fh.read(4096)
    except (OSError, EOFError):
        head = b""
    first = head.decode("latin-1").splitlines()[:1]
    if first and _LABEL in first[0]:
        return True
    return bool(_RINEX_SUFFIX.search(p.name))


def select_at_epoch(eph: Ephemeris, t_gps_s: float,
                    max_age_s: float = MAX_EPH_AGE_S) -> Ephemeris:  # fmt: skip
    """One healthy record per satellite, the nearest in ``toe`` to ``t_gps_s`` and at most
    ``max_age_s`` from it (module doc); possibly empty. Sorted by system then PRN."""
    ok = np.asarray(eph.health) == 0
    if not ok.any():
        return Ephemeris(*[np.asarray(f)[:0] for f in eph])
    sel = select_records(Ephemeris(*[np.asarray(f)[ok] for f in eph]), t_gps_s)
    fresh = np.abs(sel.toe_gps_s - float(t_gps_s)) <= max_age_s
    return Ephemeris(*[np.asarray(f)[fresh] for f in sel])


def orbits_from_file(path, t_gps_s: float, *, field: str) -> OrbitSet:
    """The :class:`OrbitSet` (NumPy float64) of the almanac or RINEX navigation file ``path``
    at ``t_gps_s`` (GPS seconds); any problem: one-line InputError naming ``field`` (the
    scenario key) and the file."""
    file = str(path)
    if not Path(path).is_file():
        raise InputError("almanac file not found", field=field, value=file)
    try:
        if not is_rinex(path):
            alm = read_almanac(path, near_week=gps_week_tow(t_gps_s)[0])
            return orbit_set(alm, t_gps_s, file=file, dtype=None)
        eph = read_rinex_nav(path)
    except InputError as ex:
        inner = f"{field}: {ex.field}" if ex.field else field
        raise InputError(ex.message, field=inner, file=ex.file or file, value=ex.value) from None
    sel = select_at_epoch(eph, t_gps_s)
    if not len(sel.prn):
        age = np.min(np.abs(eph.toe_gps_s - float(t_gps_s))) / 3600.0
        raise InputError(
            f"no healthy GPS or Galileo ephemeris within {MAX_EPH_AGE_S / 3600:g} h of the "
            f"epoch (nearest toe {age:.1f} h away): use a navigation file of the scenario's day",
            field=field, file=file,
        )  # fmt: skip
    return ephemeris_orbit_set(sel, t_gps_s, dtype=None)
