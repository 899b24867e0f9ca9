"""A GNSS receiver that sees the city's geometry (issue 13; not in the paper, whose GPS is the
lookup table of Table 5 by ALT/SL class, the ``gps`` type).

At each acquisition step ``k`` (``t = k dt`` after the scenario's ``[montecarlo] epoch``):

1. satellites: positions ``s_i(t) (ns, 3)`` in the city frame by Keplerian propagation of the
   almanac (:func:`urbannav.gnss.orbits.sat_local`, inside the jitted step: the orbit terms are
   ``(ns,)`` constants, so a study of any duration needs no per-step table and any chunking
   gives the same positions);
2. visibility at the TRUE position ``p`` (:func:`urbannav.gnss.visibility.receiver_visibility`,
   the one the maps of ``urbannav city gnss`` use too): the almanac's health (an unhealthy
   satellite is never received),
   elevation mask ``mask_deg``, line of sight against every building, sky bridge and mast;
   ``nlos = "reflect"`` adds blocked satellites reached by a single wall bounce, with their
   excess path ``e_i`` as range bias; up to ``max_sats`` received satellites (highest first,
   the receiver's channels; a static shape) are used;
3. reduced pseudoranges (float32-safe, :func:`urbannav.gnss.receiver.reduced_range`)
   ``y_i = |s_i - p| - |s_i| + b + e_i + eps_i``, ``eps_i ~ N(0, sigma_i^2)``,
   ``sigma_i^2 = a^2 + b_el^2 / sin(el_i)`` (RTKLIB; ``noise.pseudorange_a`` = a,
   ``noise.pseudorange_b`` = b_el, defaults 3 m each; ``sigma_model = "constant"``:
   ``sigma = a``), receiver clock bias ``b ~ N(0, clock_sigma_m^2)`` drawn per acquisition
   (it cancels in both couplings);
4. into the filter (``filter_noise.pseudorange_a/_b``: the sigma model the receiver and the
   filter assume, default the true one):

   * ``coupling = "loose"``: the receiver's weighted least-squares fix (position and clock,
     >= 4 satellites) is a measurement of ``(x_N, x_E, h)`` with the receiver-reported
     covariance ``R = [(G^T W G)^-1]_{pos}``; fused whitened, ``z = L^-1 p_fix``,
     ``h(x) = L^-1 x[x_N, x_E, h]``, ``R = L L^T`` (:mod:`urbannav.gnss.coupling`); no fix
     with fewer than 4 satellites;
   * ``coupling = "tight"``: between-satellite single differences to the highest received
     satellite ``r``, ``z_i = y_i - y_r``, ``h_i(x) = d_i(p) - d_r(p)`` (nonlinear, clock-free,
     ``d_i = |s_i - p| - |s_i|``), ``R = diag(sigma_i^2) + sigma_r^2 1 1^T`` whitened; ``m =
     max_sats`` rows, unused rows zero; valid with >= 2 satellites, so 2 or 3 still help.

   The satellites, the reference and the whitening of each acquisition are its ``aux``
   pytree, stored with the measurement in the delay line and handed to ``h(x, aux)`` at
   arrival (delay as for every sensor, default 0.1 s; stochastic cloning unchanged).

Availability: the class table (``availability``, default every class) AND the receiver's own
rule above. Diagnostics (``DIAGNOSTICS``, recorded on the recording grid): received and NLOS
satellites (of the ``max_sats`` used), HDOP and PDOP of the received set (NaN with fewer than
4), ``fix`` = 1 when the measurement would be valid; the engine records those of the sensor's
latest acquisition (computed with it from the same visibility evaluation,
:func:`measure_diagnostics`), and at t = 0 those at the initial true state.

Traced settings (issue 13): ``nlos``, ``coupling``, ``mask_deg``, the sigma(el) parameters
``a``/``b`` (true and filter), ``clock_sigma_m`` and the class availability are engine inputs
(``NoiseParams.options``, :func:`traced_options`; ``available``), not compiled structure
(:func:`structure`), so that a study over them (the transitions study's five GPS rows) compiles
one program per filter. Both couplings use ``m = max(3, min(max_sats, satellites))`` rows
(loose: its three rows, the others zero; :func:`urbannav.gnss.coupling.gnss_h`); the coupling
and the NLOS option are ``lax.cond`` branches on unbatched flags, so a point runs only its
own; with the availability false in every class (``"none"``: a study's shared suite) the
receiver computes nothing and records NaN diagnostics.

Scenario keys (``[sensors.NAME]``, ``type = "gnss"``): ``constellations`` (``["gps"]``,
``["galileo"]`` or both; default ``["gps"]``), ``almanac`` (a YUMA/SEM almanac or a RINEX 2/3
navigation file of GPS/Galileo broadcast ephemerides, :mod:`urbannav.gnss.navfile`, instead
of the nominal constellations; relative paths from the working directory), ``mask_deg`` (10),
``nlos`` (``"exclude"``), ``coupling`` (``"loose"``), ``sigma_model`` (``"rtklib"``),
``max_sats`` (12), ``clock_sigma_m`` (100 m).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import Field

# digest(*trees): what a bound instance is compared by (the arrays of its NumPy pytrees)
from urbannav.digest import leaves_digest as digest
from urbannav.errors import InputError
from urbannav.gnss import coupling as _coupling
from urbannav.gnss import shadow_fix as _sm
from urbannav.gnss.almanac import combine, constellation
from urbannav.gnss.frames import Origin, utc_to_gps_seconds
from urbannav.gnss.gating import gate_at_prior
from urbannav.gnss.gating import gate_threshold as sd_gate_threshold
from urbannav.gnss.navfile import orbits_from_file
from urbannav.gnss.nlos_prediction import MITIGATION_MODES, mitigate
from urbannav.gnss.orbits import OrbitSet, orbit_set, sat_local
from urbannav.gnss.raim import raim_fde, raim_tables
from urbannav.gnss.receiver import dop, geometry_matrix, reduced_range, sigma_el_m, wls_fix
from urbannav.gnss.visibility import (
    Scene,
    inside_building,
    receiver_visibility,
    scene_from_city,
)
from urbannav.measurement import MeasModel
from urbannav.sensors.types import Resolved, nested
from urbannav.sensors.types.base import SensorModel, class_index, positive_sigma
from urbannav.states import STATE_INDEX

#: the gnss sensor's scenario keys (``nlos`` and ``mask_deg`` are shared with LTE OTDOA)
SCHEMA: dict[str, tuple[Any, Any]] = {  # fmt: skip
    "constellations": (
        list[Literal["gps", "galileo"]] | None,
        Field(None, min_length=1, description='gnss: satellites, ["gps"], ["galileo"] or both'),
    ),
    "almanac": (
        str | None,
        Field(None, description="gnss: a YUMA/SEM almanac or RINEX nav file (nominal: none)"),
    ),
    "mask_deg": (
        float | None,
        Field(None, ge=0.0, lt=90.0, description="gnss, lte: elevation mask (deg), default 10"),
    ),
    "nlos": (
        Literal["exclude", "reflect"] | None,
        Field(None, description='gnss, lte: blocked signals "exclude"d or single-bounce "reflect"'),
    ),
    "coupling": (
        Literal["loose", "tight"] | None,
        Field(None, description='gnss: "loose" (the receiver fix) or "tight" (pseudoranges)'),
    ),
    "sigma_model": (
        Literal["rtklib", "constant"] | None,
        Field(None, description="gnss: pseudorange sigma(el), a^2 + b^2/sin(el) or a"),
    ),
    "max_sats": (
        int | None,
        Field(None, ge=4, le=64, description="gnss: receiver channels (static shape), 12"),
    ),
    "clock_sigma_m": (
        float | None,
        Field(None, ge=0.0, le=1.0e5, description="gnss: receiver clock bias 1-sigma (m), 100"),
    ),
    "nlos_mitigation": (
        Literal["none", "3dma-exclude", "3dma-weight"] | None,
        Field(
            None,
            description='gnss: 3DMA NLOS handling from the filter\'s prior: "none", '
            '"3dma-exclude" or "3dma-weight"; unset: no prediction',
        ),
    ),
    "raim": (
        bool | None,
        Field(
            None,
            description="gnss: RAIM FDE in the fix (loose), per-satellite gates "
            "(tight); unset: none",
        ),
    ),
    "raim_p_fa": (float | None, Field(None, gt=0.0, lt=1.0, description="gnss: RAIM p_fa, 1e-3")),
    "raim_p_md": (float | None, Field(None, gt=0.0, lt=1.0, description="gnss: HPL p_md, 1e-3")),
    "nlos_sigma_m": (
        float | None,
        Field(
            None,
            gt=0.0,
            le=1.0e3,
            allow_inf_nan=False,
            description="gnss: 3dma-weight's added NLOS 1-sigma (m), 30",
        ),
    ),
    **_sm.SCHEMA,  # shadow_matching (urbannav.gnss.shadow_fix)
}
FIELDS: tuple[str, ...] = tuple(SCHEMA)
STATES = ("x_N", "x_E", "h")
POS = tuple(STATE_INDEX[s] for s in STATES)
NOISE_KEYS = ("pseudorange_a", "pseudorange_b")
DIAGNOSTICS = ("sats_received", "sats_nlos", "hdop", "pdop", "fix")
#: with an NLOS mitigation: of the received satellites, those the prediction took out
#: (``3dma-exclude``) or down-weighted (``3dma-weight``) that were NLOS, and that were LOS
MITIGATION_DIAGNOSTICS = ("mitigated_nlos", "mitigated_los")
MITIGATIONS = MITIGATION_MODES
#: with ``raim`` set: satellites the FDE excluded, the final test failed (1) and the
#: horizontal protection level (m) of the latest fix (NaN in tight coupling)
RAIM_DIAGNOSTICS = ("raim_excluded", "raim_flagged", "hpl_m")


@dataclass(frozen=True)
class Bound:
    """What :func:`resolve` binds from the city and the site (NumPy float64): the obstacle
    scene, the orbit terms at the epoch, the origin, the clock step. Compared and hashed by
    ``key`` (a digest of the arrays, the origin, the epoch and the step), so that studies over
    the same city and sky share one compiled program (the arrays are closed-over constants)."""

    scene: Scene = dataclasses.field(compare=False, hash=False)
    orbits: OrbitSet = dataclasses.field(compare=False, hash=False)
    origin: Origin
    dt_s: float
    epoch: str
    key: str = ""


@dataclass(frozen=True)
class GnssParams:
    """Settings of a gnss instance (module doc); ``bound`` is set by :func:`resolve`. The
    engine reads ``nlos``, ``coupling``, ``mask_deg``, the sigmas and ``clock_sigma_m`` as
    traced :class:`GnssOptions` (:func:`traced_options`); the rest is static structure."""

    constellations: tuple[str, ...]
    almanac: str | None
    mask_deg: float
    nlos: str
    coupling: str
    sigma_model: str
    a_m: float
    b_m: float
    filter_a_m: float
    filter_b_m: float
    max_sats: int
    clock_sigma_m: float
    bound: Bound | None = None
    #: ``None`` (no prediction: the program of a receiver without it), ``"none"``,
    #: ``"3dma-exclude"``, ``"3dma-weight"`` (traced among the three)
    nlos_mitigation: str | None = None
    nlos_sigma_m: float = 30.0
    #: ``None`` (no RAIM in the program), True / False (traced)
    raim: bool | None = None
    raim_p_fa: float = 1e-3
    raim_p_md: float = 1e-3
    shadow_matching: bool | None = None  #: ``None``: none in the program; True / False traced


class GnssOptions(NamedTuple):
    """A gnss instance's traced settings (``NoiseParams.options``): the true ones in the
    true parameters, the filter's sigma(el) in the filter's (module doc)."""

    reflect: Any  #: bool (), ``nlos = "reflect"``
    tight: Any  #: bool (), ``coupling = "tight"``
    mask_deg: Any  #: ()
    a_m: Any  #: (), sigma(el) parameter a (m)
    b_m: Any  #: (), sigma(el) parameter b (m)
    clock_sigma_m: Any  #: (), receiver clock bias 1-sigma (m)
    #: int32 (), 0 none, 1 3dma-exclude, 2 3dma-weight (``MITIGATIONS``)
    mitigation: Any = None
    nlos_sigma_m: Any = None  #: (), 3dma-weight's added 1-sigma (m)
    raim: Any = None  #: bool (), RAIM FDE on
    raim_tables: Any = None  #: :class:`urbannav.gnss.raim.RaimTables` (thresholds, p_bias)
    #: (), tight coupling's per-satellite gate on ``nu_i^2 / S_ii``: ``chi2.isf(raim_p_fa, 1)``
    raim_row_gate: Any = None
    shadow: Any = None  #: bool (), shadow matching on (``urbannav.gnss.shadow_fix``)


def traced_options(inst, dtype, filter: bool = False) -> GnssOptions:
    """The instance's :class:`GnssOptions` as arrays of ``dtype`` (the filter's sigma(el)
    parameters when ``filter``)."""
    p: GnssParams = inst.extra
    a, b = (p.filter_a_m, p.filter_b_m) if filter else (p.a_m, p.b_m)
    return GnssOptions(
        reflect=jnp.asarray(p.nlos == "reflect"),
        tight=jnp.asarray(p.coupling == "tight"),
        mask_deg=jnp.asarray(p.mask_deg, dtype),
        a_m=jnp.asarray(a, dtype),
        b_m=jnp.asarray(b, dtype),
        clock_sigma_m=jnp.asarray(p.clock_sigma_m, dtype),
        **(
            {}
            if p.nlos_mitigation is None
            else {
                "mitigation": jnp.asarray(MITIGATIONS.index(p.nlos_mitigation), jnp.int32),
                "nlos_sigma_m": jnp.asarray(p.nlos_sigma_m, dtype),
            }
        ),
        **(
            {}
            if p.raim is None
            else {
                "raim": jnp.asarray(bool(p.raim)),
                "raim_tables": raim_tables(inst.m, p.raim_p_fa, p.raim_p_md, dtype),
                "raim_row_gate": jnp.asarray(sd_gate_threshold(p_fa=p.raim_p_fa), dtype),
            }
        ),
        **_sm.options(p),
    )


def structure(inst):
    """The instance without its traced settings (what the compiled program depends on): of
    the NLOS mitigation only whether the receiver predicts at all."""
    mit = None if inst.extra.nlos_mitigation is None else "traced"
    raim = None if inst.extra.raim is None else True
    extra = dataclasses.replace(inst.extra, nlos="", coupling="", mask_deg=0.0, a_m=0.0,
                                b_m=0.0, filter_a_m=0.0, filter_b_m=0.0,
                                clock_sigma_m=0.0, nlos_mitigation=mit,
                                nlos_sigma_m=0.0, raim=raim, raim_p_fa=0.0, raim_p_md=0.0,
                                shadow_matching=_sm.structure(inst.extra))  # fmt: skip
    return dataclasses.replace(inst, extra=extra)


def rows(max_sats: int, n_sats: int | None = None) -> int:
    """Measurement rows of either coupling: ``max(3, min(max_sats, n_sats))``."""
    ms = max_sats if n_sats is None else min(max_sats, n_sats)
    return max(3, ms)


def _sigma(value: Any, field_: str) -> float:
    return positive_sigma(value, field_, "a pseudorange sigma", "m")


def configure(cfg, d, rate_hz: float, prefix: str) -> Resolved:
    """Settings and sigma(el) parameters; ``m`` = :func:`rows` (either coupling)."""
    for which in ("noise", "filter_noise"):
        extra = set(getattr(cfg, which)) - set(NOISE_KEYS)
        if extra:
            raise InputError(
                "a gnss sensor's noise keys are pseudorange_a and pseudorange_b (m)",
                field=f"{prefix}.{which}.{sorted(extra)[0]}",
            )
    a = _sigma(cfg.noise.get("pseudorange_a", d.sigma["pseudorange_a"][0, 0]),
               f"{prefix}.noise.pseudorange_a")  # fmt: skip
    b = _sigma(cfg.noise.get("pseudorange_b", d.sigma["pseudorange_b"][0, 0]),
               f"{prefix}.noise.pseudorange_b")  # fmt: skip
    fa = _sigma(cfg.filter_noise.get("pseudorange_a", a), f"{prefix}.filter_noise.pseudorange_a")
    fb = _sigma(cfg.filter_noise.get("pseudorange_b", b), f"{prefix}.filter_noise.pseudorange_b")
    cons = tuple(cfg.constellations or ("gps",))
    if len(set(cons)) != len(cons):
        raise InputError("constellations repeat", field=f"{prefix}.constellations", value=cons)
    p = GnssParams(
        constellations=cons,
        almanac=cfg.almanac,
        mask_deg=10.0 if cfg.mask_deg is None else float(cfg.mask_deg),
        nlos=cfg.nlos or "exclude",
        coupling=cfg.coupling or "loose",
        sigma_model=cfg.sigma_model or "rtklib",
        a_m=a,
        b_m=b,
        filter_a_m=fa,
        filter_b_m=fb,
        max_sats=12 if cfg.max_sats is None else int(cfg.max_sats),
        clock_sigma_m=100.0 if cfg.clock_sigma_m is None else float(cfg.clock_sigma_m),
        nlos_mitigation=cfg.nlos_mitigation,
        nlos_sigma_m=30.0 if cfg.nlos_sigma_m is None else float(cfg.nlos_sigma_m),
        raim=cfg.raim,
        raim_p_fa=1e-3 if cfg.raim_p_fa is None else float(cfg.raim_p_fa),
        raim_p_md=1e-3 if cfg.raim_p_md is None else float(cfg.raim_p_md),
        shadow_matching=cfg.shadow_matching,
    )
    ones = nested([np.ones((3, 3))] * rows(p.max_sats))
    return Resolved(STATES, POS, ones, ones, p)


def resolve(inst, city, site=None):
    """Bind the satellites over the city at the site's epoch, the obstacles and the clock."""
    if site is None:
        raise ValueError(f"sensor {inst.name}: a gnss sensor needs the site (origin, epoch)")
    p: GnssParams = inst.extra
    t_gps = utc_to_gps_seconds(site.epoch, field="montecarlo.epoch")
    if p.almanac is not None:  # a YUMA/SEM almanac or a RINEX navigation file (by content)
        orb = orbits_from_file(p.almanac, t_gps, field=f"sensors.{inst.name}.almanac")
    else:
        alm = combine(*[constellation(c, site.epoch) for c in p.constellations])
        orb = orbit_set(alm, t_gps, dtype=None)
    scene = scene_from_city(city, dtype=None)
    _sm.check(p, scene, f"sensors.{inst.name}")  # tight coupling, no buildings: refused
    bound = Bound(scene, orb, site.origin, float(site.dt_s), site.epoch, digest(scene, orb))
    # one row per channel, at most as many as there are satellites (at least loose's 3)
    ones = nested([np.ones((3, 3))] * rows(p.max_sats, int(orb.a_m.shape[0])))
    return dataclasses.replace(inst, sigma_table=ones, filter_sigma_table=ones,
                               extra=dataclasses.replace(p, bound=bound))  # fmt: skip


def meas_model(inst) -> MeasModel:
    """Loose: the whitened fix; tight: whitened single differences (module doc); the
    coupling travels with each measurement (``aux.tight``, :func:`urbannav.gnss.coupling.gnss_h`)."""
    return MeasModel(h=_coupling.gnss_h)


def sigma_valid(inst, env, p, dtype):
    """The class table's availability (the receiver adds its own); sigma: the whitened 1."""
    a, s = class_index(env)
    return jnp.ones((inst.m,), dtype), p.available[a, s]


def _cast(tree, dtype):
    return type(tree)(
        *[jnp.asarray(v, dtype) if np.issubdtype(np.asarray(v).dtype, np.floating) else
          jnp.asarray(v) for v in tree]
    )  # fmt: skip


def _sky(inst, x_true, k, dtype, o: GnssOptions):
    """Satellites and what the receiver at the true position receives at step ``k``: the
    ``max_sats`` best (received first, by elevation): ``(pos (3,), sat (ms, 3), el (ms,),
    received (ms,), nlos (ms,), excess (ms,))``; ``o``: the traced options (mask, NLOS)."""
    p: GnssParams = inst.extra
    b = p.bound
    if b is None:
        raise ValueError(f"sensor {inst.name}: gnss sensor not resolved with the city")
    orb = _cast(b.orbits, dtype)
    scene = _cast(b.scene, dtype)
    t = jnp.asarray(k, dtype) * jnp.asarray(b.dt_s, dtype)
    sat = sat_local(orb, t, b.origin).astype(dtype)
    pos = jnp.asarray(x_true, dtype)[jnp.asarray(POS)]
    # the receiver's visibility, shared with the maps (mask, health, NLOS, channels)
    vis, sel = receiver_visibility(scene, pos, sat, orb.healthy, mask_deg=o.mask_deg,
                                   nlos=o.reflect, max_sats=p.max_sats)  # fmt: skip
    return pos, sat[sel], vis.el_rad[sel], vis.received[sel], vis.nlos[sel], vis.excess_m[sel]


def _on(params) -> Any:
    """Whether the receiver can deliver in some class (bool ``()``; unbatched in the engine):
    with the availability false everywhere it computes nothing (module doc)."""
    return jnp.any(params.available)


def _mitigate(inst, sat, rec, nlos, sig_f, o: GnssOptions, prior, dtype):
    """3D-mapping-aided NLOS handling of one acquisition from the filter's prior (``prior =
    (mean, cov)``; its ``x_N, x_E, h`` block): :func:`urbannav.gnss.nlos_prediction.mitigate`
    with the traced mode, ``nlos_sigma_m`` and mask -> ``(used, filter sigma, counts)``."""
    mean, cov = prior
    ip = jnp.asarray(POS)
    mu = jnp.asarray(mean, dtype)[ip]
    sig = jnp.asarray(cov, dtype)[ip][:, ip]
    scene = _cast(inst.extra.bound.scene, dtype)
    return mitigate(scene, sat, rec, nlos, sig_f, o.mitigation, o.nlos_sigma_m, o.mask_deg,
                    mu, sig)  # fmt: skip


def _gate_rows(sat, y, sig_f, used, el, prior, o: GnssOptions, dtype):
    """Tight coupling's integrity check (``raim = true``): the satellites kept after the
    per-satellite gates of the single differences against the filter's prior position
    (:func:`urbannav.gnss.gating.gate_at_prior`), where ``o.raim``."""
    mean, cov = prior
    ip = jnp.asarray(POS)
    mu = jnp.asarray(mean, dtype)[ip]
    sig = jnp.asarray(cov, dtype)[ip][:, ip]
    g = gate_at_prior(sat, y, sig_f, used, el, mu, sig, o.raim_row_gate)
    return jnp.where(o.raim, used & ~g.rejected, used)


def _acquire(inst, x_true, env, key, k, dtype, params, filter_params, prior=None):
    """The acquisition at step ``k`` and its diagnostics: ``((z (m,), filter sigma (m,) ones,
    valid (), aux), diagnostics tuple)``; nothing computed (placeholders, NaN diagnostics)
    with the availability false in every class. ``prior``: the filter's latest ``(mean,
    cov)``, for the NLOS mitigation (:func:`_mitigate`)."""
    p: GnssParams = inst.extra
    o: GnssOptions = params.options
    fo: GnssOptions = filter_params.options
    m = inst.m

    def real():
        sky = _sky(inst, x_true, k, dtype, o)
        pos, sat, el, rec, nlos, excess = sky
        k_clock, k_eps = jax.random.split(key)
        clock = o.clock_sigma_m * jax.random.normal(k_clock, (), dtype)
        sig = sigma_el_m(el, o.a_m, o.b_m, p.sigma_model).astype(dtype)
        eps = jax.random.normal(k_eps, el.shape, dtype)
        y = reduced_range(sat, pos) + clock + excess + sig * eps
        sig_f = sigma_el_m(el, fo.a_m, fo.b_m, p.sigma_model).astype(dtype)
        a, s = class_index(env)
        table_ok = params.available[a, s]
        used, mitigated = rec, ()
        if p.nlos_mitigation is not None:  # static: the receiver predicts from the prior
            used, sig_f, mitigated = _mitigate(inst, sat, rec, nlos, sig_f, o, prior, dtype)
        sm = _sm.prepare(inst, pos, k, key, prior, o, dtype)  # shadow matching (no key: none)

        def loose():
            if p.raim is None:  # static: no RAIM in the program
                fix = wls_fix(sat, y, sig_f, used, reduced=True)
                return _coupling.loose_rows(_sm.apply(fix, sm), sat, m), ()
            # RAIM FDE (urbannav.gnss.raim): with o.raim False nothing is excluded and the
            # fix is the plain WLS one; a failed final test makes the fix invalid
            res = raim_fde(sat, y, sig_f, used, o.raim_tables, reduced=True, enabled=o.raim)
            rows = _coupling.loose_rows(_sm.apply(res.fix, sm), sat, m)
            bad = o.raim & res.flagged
            rows = (rows[0], rows[1], rows[2] & ~bad, rows[3])
            stats = (jnp.sum(res.excluded).astype(dtype), res.flagged.astype(dtype),
                     res.hpl_m.astype(dtype))  # fmt: skip
            return rows, stats

        def tight():
            if p.raim is None:  # static
                return _coupling.tight_rows(sat, y, sig_f, used, el, m), ()
            # per-satellite gates of the single differences against the filter's prior
            kept = _gate_rows(sat, y, sig_f, used, el, prior, o, dtype)
            nan = jnp.asarray(jnp.nan, dtype)
            n_gated = jnp.sum(used & ~kept).astype(dtype)
            return _coupling.tight_rows(sat, y, sig_f, kept, el, m), (n_gated, nan, nan)

        (z, ones, valid, aux), raim_stats = jax.lax.cond(o.tight, tight, loose)
        out = (z.astype(dtype), ones.astype(dtype), valid & table_ok,
               aux._replace(sat_m=aux.sat_m.astype(dtype), L_inv=aux.L_inv.astype(dtype)))  # fmt: skip
        return out, (*_diagnostics_of(sky, o, dtype), *mitigated, *raim_stats, *sm.diagnostics)

    def off():
        aux = _coupling.GnssAux(jnp.full((m, 3), 2.0e7, dtype), jnp.asarray(0, jnp.int32),
                                jnp.zeros(m, bool), jnp.eye(m, dtype=dtype), o.tight)  # fmt: skip
        out = (jnp.zeros(m, dtype), jnp.ones(m, dtype), jnp.asarray(False), aux)
        return out, _nan_diagnostics(dtype, len(diagnostic_names(inst)))

    if (p.nlos_mitigation is not None or p.raim is not None) and prior is None:
        raise ValueError(f"sensor {inst.name}: the NLOS mitigation and RAIM need the prior")
    return jax.lax.cond(_on(params), real, off)


def measure(inst, x_true, env, key, k, dtype, params, filter_params, prior=None):
    """The acquisition at step ``k``: ``(z (m,), filter sigma (m,) ones, valid (), aux)``."""
    return _acquire(inst, x_true, env, key, k, dtype, params, filter_params, prior)[0]


def measure_diagnostics(inst, x_true, env, key, k, dtype, params, filter_params, prior=None):
    """The acquisition at step ``k`` and its ``DIAGNOSTICS`` from the same visibility
    evaluation: ``((z, filter sigma, valid, aux), diagnostics tuple)`` (what the engine records
    on the grid: the latest acquisition's satellites and DOP)."""
    return _acquire(inst, x_true, env, key, k, dtype, params, filter_params, prior)


def diagnostic_names(inst) -> tuple[str, ...]:
    """The per-step diagnostics this sensor records (module doc); with an NLOS mitigation
    also ``MITIGATION_DIAGNOSTICS``."""
    out = DIAGNOSTICS
    if inst.extra.nlos_mitigation is not None:
        out = out + MITIGATION_DIAGNOSTICS
    if inst.extra.raim is not None:
        out = out + RAIM_DIAGNOSTICS
    return out + _sm.names(inst.extra)


def _nan_diagnostics(dtype, n: int = len(DIAGNOSTICS)):
    return tuple(jnp.asarray(jnp.nan, dtype) for _ in range(n))


def _diagnostics_of(sky, o: GnssOptions, dtype):
    """``DIAGNOSTICS`` of one sky (:func:`_sky`'s tuple): received and NLOS satellites of the
    ``max_sats`` used, HDOP and PDOP of the received set from ``(G^T G)^-1`` (NaN with fewer
    than 4), and ``fix`` (1 with >= 4 satellites loose, >= 2 tight)."""
    pos, sat, _, rec, nlos, _ = sky
    n = jnp.sum(rec)
    d = dop(geometry_matrix(sat, pos), rec)
    nan = jnp.asarray(jnp.nan, dtype)
    need = jnp.where(o.tight, 2, 4)
    return (
        n.astype(dtype),
        jnp.sum(nlos & rec).astype(dtype),
        jnp.where(n >= 4, d.hdop, nan).astype(dtype),
        jnp.where(n >= 4, d.pdop, nan).astype(dtype),
        (n >= need).astype(dtype),
    )


def diagnostics(inst, x_true, env, k, dtype, params):
    """``DIAGNOSTICS`` at the true state at step ``k`` (module doc), as a tuple; ``params``:
    the traced true parameters. Without an acquisition (and so without the filter's prior)
    the mitigation's counts are NaN."""
    o: GnssOptions = params.options
    n_extra = len(diagnostic_names(inst)) - len(DIAGNOSTICS)

    def real():
        nan = _nan_diagnostics(dtype, n_extra)
        return (*_diagnostics_of(_sky(inst, x_true, k, dtype, o), o, dtype), *nan)

    n = len(diagnostic_names(inst))
    return jax.lax.cond(_on(params), real, lambda: _nan_diagnostics(dtype, n))


def inside(bound_scene: Scene, points) -> np.ndarray:
    """Whether each of ``points (n, 3)`` lies inside a building (set-up helper)."""
    dtype = jnp.result_type(float)
    sc = _cast(bound_scene, dtype)
    return np.asarray(jax.vmap(lambda q: inside_building(sc, q))(jnp.asarray(points, dtype)))


class GnssModel(SensorModel):
    """A receiver that sees the city: its own acquisition (pseudoranges, fix), traced options
    and diagnostics (module doc)."""

    SCHEMA = SCHEMA
    FIELDS = FIELDS
    needs_city = True
    configure = staticmethod(configure)
    resolve = staticmethod(resolve)
    meas_model = staticmethod(meas_model)
    sigma_valid = staticmethod(sigma_valid)
    measure = staticmethod(measure)
    measure_diagnostics = staticmethod(measure_diagnostics)
    traced_options = staticmethod(traced_options)
    structure = staticmethod(structure)
    diagnostic_names = staticmethod(diagnostic_names)
    diagnostics = staticmethod(diagnostics)

    def has_own_acquisition(self, inst) -> bool:
        """Always: the receiver's fix or pseudoranges (:func:`measure`)."""
        return True

    def uses_prior(self, inst) -> bool:
        """With ``nlos_mitigation`` set (any of its values, so that a study over them shares
        one program): the filter's prior for the 3DMA prediction (:func:`_mitigate`); with
        ``raim`` set: for tight coupling's per-satellite gates (:func:`_gate_rows`)."""
        e = inst.extra
        return e.nlos_mitigation is not None or e.raim is not None or e.shadow_matching is not None


MODEL = GnssModel()
