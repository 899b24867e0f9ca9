"""Waypoint paths for constant-airspeed flight with coordinated turns: the geometry of
``profile = "route"`` (the commanded state along it is :mod:`urbannav.vehicle.route`).

Geometry (Beard & McLain 2012, ch. 10-11: straight-line following and fillets joining
waypoint legs, the Dubins-style "fillet" path manager of Sec. 11.2):

* The horizontal path joins waypoints ``W_0 ... W_m`` (x_N, x_E in m) by straight lines and,
  at each interior waypoint, a fillet that turns by ``Delta = chi_out - chi_in``. A plain
  circular fillet has a curvature step, i.e. a bank step the aircraft cannot fly; here the
  curvature ramps smoothly: ``kappa(sigma) = kappa_p S(sigma / L_t)`` on the entry,
  ``kappa_p`` on the arc, mirrored on the exit, with ``S(u) = 3u^2 - 2u^3``. Each ramp turns
  by ``kappa_p L_t / 2``, so the arc turns ``|Delta| - kappa_p L_t``. The ramp length follows
  the roll-rate limit: in a level turn ``tan(phi) = V^2 kappa / g``, and ``max dS/du = 3/2``
  gives ``L_t = 1.5 V phi_p / p_max``. Turns too small for an arc use pure ramps with a lower
  peak (``kappa_p L_t(kappa_p) = |Delta|``, bisection).
* The tightest turn is at the bank limit: ``R_min = V^2 / (g tan(phi_max))`` (the curvature
  ``kappa_max = 1 / R_min``), planned at ``phi_max - BANK_MARGIN_DEG`` (0.5 deg left for the
  loop's corrections) and slightly enlarged so that the solved body roll angle of the steady
  turn, not the wind-axis bank, is that value (they differ by ~0.7 deg at 30 deg through the
  angle of attack).
* The symmetric fillet starts and ends at the tangent distance ``T = x_e - y_e / tan|Delta|``
  from the waypoint, where ``(x_e, y_e)`` is the fillet's end point in the frame of the
  incoming leg (along, to the turn side): the path passes inside the waypoint.
* Altitude: ``h(s)`` (``s`` the ground distance along the path) changes between legs by a
  quintic blend ``h_a + (h_b - h_a) S5(u)``, ``S5 = 10u^3 - 15u^4 + 6u^5`` over
  ``L_h = 1.875 |dh| / tan(gamma_max)`` (``max S5' = 15/8``) on a straight at or next to
  the waypoint where the altitude changes (never in a turn), so that ``gamma`` and
  ``d gamma/dt`` are continuous and turns are level.
* At constant airspeed ``V`` in still air ``ds/dt = V cos(gamma)``, ``tan(gamma) = dh/ds``,
  ``d chi/dt = kappa V cos(gamma)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import cumulative_trapezoid

from urbannav.errors import InputError

#: The tightest planned turn banks this much below ``bank_max_deg`` (room for the loop).
BANK_MARGIN_DEG = 0.5
#: Turns larger than this cannot be filleted (a U-turn needs a loop).
MAX_TURN_DEG = 170.0
#: Roll acceleration allowed at the curvature ramps' ends (rad/s^2; the Aerosonde's aileron
#: gives about 3.3 rad/s^2 at 30 m/s within its 25 deg).
ROLL_ACCEL_MAX_RPS2 = 2.5
#: Shortest curvature ramp, s of flight.
MIN_RAMP_S = 0.2


def s_cubic(u):
    """``S(u) = 3u^2 - 2u^3`` on [0, 1] (clipped outside)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _s_cubic_int(u):
    """``int_0^u S = u^3 - u^4 / 2``."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 - 0.5 * u**4


def s_quintic(u):
    """``S5(u) = 10u^3 - 15u^4 + 6u^5``, with first and second derivatives (clipped)."""
    u = np.clip(u, 0.0, 1.0)
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    d1 = 30.0 * u * u * (1.0 - u) ** 2
    d2 = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, d1, d2


# --------------------------------------------------------------------------- fillets
@dataclass
class Fillet:
    """A symmetric smooth-curvature turn by ``delta_rad`` (signed, + = right, chi increasing).

    ``kappa_p`` peak curvature (1/m), ``ramp_m`` each curvature ramp, ``arc_m`` the constant
    arc; ``length_m = 2 ramp_m + arc_m``; ``tangent_m`` the distance from the fillet's ends to
    the waypoint along the legs. ``table``: sigma (k,), along (k,), side (k,) in the frame of
    the incoming leg (side positive to the turn side)."""

    delta_rad: float
    kappa_p: float
    ramp_m: float
    arc_m: float
    length_m: float
    tangent_m: float
    sigma: np.ndarray = field(repr=False)
    along: np.ndarray = field(repr=False)
    side: np.ndarray = field(repr=False)

    @property
    def sign(self) -> float:
        return 1.0 if self.delta_rad >= 0 else -1.0

    @property
    def radius_m(self) -> float:
        return 1.0 / self.kappa_p

    def theta(self, sigma):
        """Unsigned heading change at ``sigma`` (m) along the fillet."""
        s = np.clip(np.asarray(sigma, float), 0.0, self.length_m)
        k, lt, la = self.kappa_p, self.ramp_m, self.arc_m
        up = k * lt * _s_cubic_int(s / lt)
        arc = 0.5 * k * lt + k * (s - lt)
        total = k * (lt + la)
        down = total - k * lt * _s_cubic_int((self.length_m - s) / lt)
        return np.where(s <= lt, up, np.where(s <= lt + la, arc, down))

    def kappa(self, sigma):
        """Unsigned curvature (1/m) at ``sigma``."""
        s = np.clip(np.asarray(sigma, float), 0.0, self.length_m)
        lt, la = self.ramp_m, self.arc_m
        up = s_cubic(s / lt)
        down = s_cubic((self.length_m - s) / lt)
        return self.kappa_p * np.where(s <= lt, up, np.where(s <= lt + la, 1.0, down))

    def local(self, sigma):
        """(along, side) of the point at ``sigma`` in the incoming leg's frame."""
        s = np.clip(np.asarray(sigma, float), 0.0, self.length_m)
        return np.interp(s, self.sigma, self.along), np.interp(s, self.sigma, self.side)

    def points(self, corner: np.ndarray, chi_in: float, n: int = 200) -> np.ndarray:
        """``(n, 2)`` [x_N, x_E] of this fillet placed at waypoint ``corner`` (course chi_in)."""
        s = np.linspace(0.0, self.length_m, n)
        a, b = self.local(s)
        d = np.array([math.cos(chi_in), math.sin(chi_in)])
        r = np.array([-math.sin(chi_in), math.cos(chi_in)])
        p0 = np.asarray(corner, float) - self.tangent_m * d
        return p0 + a[:, None] * d + self.sign * b[:, None] * r


def ramp_length_m(kappa: float, airspeed_mps: float, g: float, roll_rate_max_rps: float) -> float:
    """Curvature ramp length ``V T`` with ``T = max(1.5 phi / p_max, sqrt(6 phi / pdot_max),
    MIN_RAMP_S)``, ``tan phi = V^2 kappa / g``: the roll rate of ``phi S(t/T)`` peaks at
    ``1.5 phi / T``, its roll acceleration at ``6 phi / T^2`` (ramp ends; the aileron's
    authority, ``ROLL_ACCEL_MAX_RPS2``)."""
    phi = math.atan(airspeed_mps**2 * kappa / g)
    T = max(1.5 * phi / roll_rate_max_rps, math.sqrt(6.0 * phi / ROLL_ACCEL_MAX_RPS2), MIN_RAMP_S)
    return airspeed_mps * T


def make_fillet(
    delta_rad: float,
    kappa_max: float,
    airspeed_mps: float,
    g: float,
    roll_rate_max_rps: float,
    *,
    what: str = "turn",
    field: str = "guidance.waypoints",
) -> Fillet:
    """The fillet for a turn ``delta_rad`` (signed) with peak curvature ``<= kappa_max``."""
    ad = abs(float(delta_rad))
    if ad > math.radians(MAX_TURN_DEG):
        raise InputError(
            f"{what} turns by {math.degrees(ad):.0f} deg; at most {MAX_TURN_DEG:.0f} deg can be "
            "joined by a fillet (add a waypoint to fly a loop)",
            field=field,
        )

    def lt(k):
        return ramp_length_m(k, airspeed_mps, g, roll_rate_max_rps)

    k = float(kappa_max)
    if k * lt(k) > ad:  # no room for an arc: pure ramps, lower peak
        lo, hi = 0.0, k
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if mid * lt(mid) > ad:
                hi = mid
            else:
                lo = mid
        k = 0.5 * (lo + hi)
        ramp = lt(k)
        k = ad / ramp  # exact heading change
        arc = 0.0
    else:
        ramp = lt(k)
        arc = (ad - k * ramp) / k
    length = 2.0 * ramp + arc
    n = max(int(math.ceil(length / 0.02)), 50) + 1
    sig = np.linspace(0.0, length, n)
    tmp = Fillet(delta_rad, k, ramp, arc, length, 0.0, sig, sig, sig)
    th = tmp.theta(sig)
    along = cumulative_trapezoid(np.cos(th), sig, initial=0.0)
    side = cumulative_trapezoid(np.sin(th), sig, initial=0.0)
    xe, ye = along[-1], side[-1]
    tangent = xe - ye / math.tan(ad) if ad > 1e-12 else 0.5 * length
    return Fillet(float(delta_rad), k, ramp, arc, length, float(tangent), sig, along, side)


# --------------------------------------------------------------------------- path
@dataclass
class _Piece:
    kind: str  # "line" | "fillet"
    s0: float
    length: float
    p0: np.ndarray
    chi0: float
    fillet: Fillet | None = None
    corner: int = -1  # waypoint index of a fillet


@dataclass
class HorizontalPath:
    """Lines and fillets through the waypoints; ``s`` is the ground distance (m)."""

    pieces: list[_Piece]
    waypoints: np.ndarray  # (m, 2)
    corner_s: np.ndarray  # (m,) s of the fillet apex / waypoint projection
    length_m: float

    def evaluate(self, s):
        """Position (k, 2), course chi (k,) and signed curvature kappa (k,) at ``s`` (k,).
        Beyond the end: straight on along the last course."""
        s = np.atleast_1d(np.asarray(s, float))
        pos = np.zeros((len(s), 2))
        chi = np.zeros(len(s))
        kap = np.zeros(len(s))
        starts = np.array([p.s0 for p in self.pieces])
        idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(self.pieces) - 1)
        for i in np.unique(idx):
            pc = self.pieces[i]
            m = idx == i
            sig = s[m] - pc.s0
            d = np.array([math.cos(pc.chi0), math.sin(pc.chi0)])
            if pc.kind == "line":
                pos[m] = pc.p0 + sig[:, None] * d
                chi[m] = pc.chi0
            else:
                f = pc.fillet
                r = np.array([-math.sin(pc.chi0), math.cos(pc.chi0)])
                a, b = f.local(sig)
                pos[m] = pc.p0 + a[:, None] * d + f.sign * b[:, None] * r
                chi[m] = pc.chi0 + f.sign * f.theta(sig)
                kap[m] = f.sign * f.kappa(sig)
        return pos, chi, kap

    def varying_intervals(self) -> list[tuple[float, float]]:
        """The curvature ramps as (s_a, s_b)."""
        out = []
        for pc in self.pieces:
            if pc.kind == "fillet":
                f = pc.fillet
                out.append((pc.s0, pc.s0 + f.ramp_m))
                out.append((pc.s0 + f.ramp_m + f.arc_m, pc.s0 + f.length_m))
        return out


def leg_courses(waypoints: np.ndarray) -> np.ndarray:
    d = np.diff(waypoints, axis=0)
    return np.arctan2(d[:, 1], d[:, 0])


def wrap_pi(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def build_horizontal(
    waypoints_m: np.ndarray,
    kappa: Sequence[float | None],
    *,
    airspeed_mps: float,
    g: float,
    roll_rate_max_rps: float,
    field: str = "guidance.waypoints",
    names: Sequence[str] | None = None,
) -> HorizontalPath:
    """Lines and fillets through ``waypoints_m`` (m, 2); ``kappa[i]`` the peak curvature of the
    fillet at interior waypoint ``i`` (entries 0 and m-1 unused). Raises :class:`InputError`
    naming the waypoint when two fillets (or a fillet and an end) do not fit on a leg."""
    w = np.asarray(waypoints_m, float)
    m = len(w)
    names = list(names) if names is not None else [f"{field}[{i}]" for i in range(m)]
    seg = np.diff(w, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    for i, L in enumerate(seg_len):
        if L < 1e-6:
            raise InputError("repeats the previous waypoint", field=names[i + 1])
    chi = leg_courses(w)
    fillets: list[Fillet | None] = [None] * m
    for i in range(1, m - 1):
        dchi = float(wrap_pi(chi[i] - chi[i - 1]))
        if abs(dchi) < 1e-9:
            continue
        fillets[i] = make_fillet(
            dchi, float(kappa[i]), airspeed_mps, g, roll_rate_max_rps,
            what=f"the route at {names[i]}", field=names[i],
        )  # fmt: skip
    pieces: list[_Piece] = []
    corner_s = np.zeros(m)
    s = 0.0
    start = w[0].copy()
    for i in range(m - 1):
        t_in = fillets[i].tangent_m if fillets[i] is not None else 0.0
        t_out = fillets[i + 1].tangent_m if fillets[i + 1] is not None else 0.0
        straight = seg_len[i] - t_in - t_out
        if straight < -1e-6:
            R = [f"{fillets[j].radius_m:.1f} m" for j in (i, i + 1) if fillets[j] is not None]
            raise InputError(
                f"leg {i} ({names[i]} -> {names[i + 1]}) is {seg_len[i]:.1f} m long but its turns "
                f"(radius {', '.join(R)}, at the bank limit or the radius chosen) need "
                f"{t_in + t_out:.1f} m: no room for a fillet; move the waypoints apart, raise "
                "bank_max_deg or fly slower",
                field=names[i + 1] if t_out > 0 else names[i],
                value=[float(v) for v in w[i + 1]],
            )
        straight = max(straight, 0.0)
        d = seg[i] / seg_len[i]
        pieces.append(_Piece("line", s, straight, start.copy(), float(chi[i])))
        s += straight
        if i + 1 < m - 1 and fillets[i + 1] is not None:
            f = fillets[i + 1]
            p0 = w[i + 1] - f.tangent_m * d
            pieces.append(_Piece("fillet", s, f.length_m, p0, float(chi[i]), f, i + 1))
            corner_s[i + 1] = s + 0.5 * f.length_m
            s += f.length_m
            start = w[i + 1] + f.tangent_m * np.array([math.cos(chi[i + 1]), math.sin(chi[i + 1])])
        else:
            corner_s[i + 1] = s
            start = w[i + 1].copy()
    return HorizontalPath(pieces, w, corner_s, s)


# --------------------------------------------------------------------------- altitude
@dataclass
class AltitudeProfile:
    """``h(s) = h0 + sum_j dh_j S5((s - a_j) / L_j)`` (blends must not overlap)."""

    h0: float
    starts: np.ndarray  # (j,)
    lengths: np.ndarray
    steps: np.ndarray

    def evaluate(self, s):
        """h, dh/ds, d2h/ds2 at ``s`` (k,)."""
        s = np.atleast_1d(np.asarray(s, float))
        h = np.full(len(s), self.h0)
        d1 = np.zeros(len(s))
        d2 = np.zeros(len(s))
        for a, L, dh in zip(self.starts, self.lengths, self.steps, strict=True):
            v, v1, v2 = s_quintic((s - a) / L)
            h += dh * v
            d1 += dh * v1 / L
            d2 += dh * v2 / (L * L)
        return h, d1, d2

    def intervals(self) -> list[tuple[float, float]]:
        return [(float(a), float(a + L)) for a, L in zip(self.starts, self.lengths, strict=True)]


def build_altitude(
    path: HorizontalPath,
    h0_m: float,
    changes: Sequence[tuple[float, float, str]],
    climb_max_rad: float,
) -> AltitudeProfile:
    """Altitude ``h0_m``, changed to ``h`` at ground distance ``s`` for each ``(s, h, name)``
    of ``changes`` (in order). A change is flown on a straight, never in a turn (so a turn's
    bank is that of the level turn): from ``s`` if ``s`` is on a straight with room, else from
    the start of the next straight, else ending at the end of the previous one. Raises
    :class:`InputError` naming ``name`` when no straight next to ``s`` is long enough for
    ``L_h = 1.875 |dh| / tan(climb_max)``."""
    lines = [pc for pc in path.pieces if pc.kind == "line"]
    starts, lengths, steps = [], [], []
    h_prev = float(h0_m)
    end_prev = 0.0
    for s_c, h_new, name in changes:
        dh = float(h_new) - h_prev
        if dh == 0.0:
            continue
        L = 1.875 * abs(dh) / math.tan(climb_max_rad)
        a = None
        for ln in lines:  # on the straight holding s, or the next one
            lo = max(ln.s0, s_c, end_prev)
            if ln.s0 + ln.length >= s_c and lo + L <= ln.s0 + ln.length + 1e-9:
                a = lo
                break
        if a is None:
            for ln in reversed(lines):  # ending on the previous straight
                if ln.s0 <= s_c and ln.length >= L and ln.s0 + ln.length - L >= end_prev - 1e-9:
                    a = ln.s0 + ln.length - L
                    break
        if a is None:
            longest = max((ln.length for ln in lines), default=0.0)
            raise InputError(
                f"an altitude change of {dh:+.1f} m at {name} needs {L:.0f} m of straight at "
                f"climb_max_deg = {math.degrees(climb_max_rad):g}; no straight near it is that "
                f"long (longest {longest:.0f} m)",
                field=name,
            )
        starts.append(a)
        lengths.append(L)
        steps.append(dh)
        h_prev = float(h_new)
        end_prev = a + L
    return AltitudeProfile(float(h0_m), np.array(starts), np.array(lengths), np.array(steps))


def min_turn_radius_m(airspeed_mps: float, bank_max_rad: float, g: float) -> float:
    """``R_min = V^2 / (g tan(phi_max))`` (m)."""
    return airspeed_mps**2 / (g * math.tan(bank_max_rad))
