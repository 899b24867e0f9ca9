"""Delayed measurements by stochastic cloning (Sec. III.E) through the fusion layer."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from filters_testkit import (
    Q_CV,
    arrival_arrays,
    kf_reference,
    linear_step,
    make_measurements,
    run_scan,
    simulate_linear,
)

from urbannav.errors import InputError
from urbannav.filters import ekf, gaussian
from urbannav.sensors.schedule import Schedule, max_in_flight, slot_of
from urbannav.sim.fusion import FusedSensor, make_filter

N = 40
X0 = np.array([0.0, 0.0, 2.0, 1.0])
P0 = np.diag([1.0, 1.0, 0.5, 0.5])


def _scenario(period, delay, phase=2, seed=0):
    rng = np.random.default_rng(seed)
    us = 0.2 * rng.standard_normal((N, 2))
    xs = simulate_linear(rng, X0, N, us)
    sensors = (
        FusedSensor("vel", (2, 3), 1, 0, 0),  # undelayed, every step
        FusedSensor("pos", (0, 1), period, phase, delay),  # delayed position fixes
    )
    sigmas = (np.array([0.3, 0.3]), np.array([0.4, 0.5]))
    meas = make_measurements(rng, xs, sensors, sigmas, N)
    return us, xs, sensors, sigmas, meas


def _arrival_steps(sensors, meas):
    s = sensors[1]
    return [ka + s.delay_steps for ka in sorted(meas[s.name]) if ka + s.delay_steps <= N]


@pytest.mark.parametrize("period,delay", [(5, 5), (3, 7), (6, 2), (4, 8)])
def test_ekf_cloning_equals_kf_fused_at_acquisition(period, delay):
    us, xs, sensors, sigmas, meas = _scenario(period, delay)
    filt = make_filter(
        "ekf", step_fn=linear_step, Q=Q_CV, sensors=sensors, mode="clone", draw_initial=False
    )
    assert filt.n_slots == max_in_flight(Schedule(period, 0, delay))
    fs0 = filt.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0))
    arrs = arrival_arrays(meas, sensors, sigmas, N)
    _, (info, states) = jax.jit(
        lambda a: run_scan(filt, fs0, jnp.asarray(us), a, jax.random.key(1))
    )(arrs)
    arrivals = _arrival_steps(sensors, meas)
    assert len(arrivals) >= 4
    for k in arrivals:
        # Reference: every delayed fix acquired up to k - delay fused at its acquisition.
        xr, Pr = kf_reference(X0, P0, us, meas, sensors, sigmas, k, cutoff={"pos": k - delay})
        np.testing.assert_allclose(states.x[k - 1, :4], xr[-1], atol=1e-9, rtol=0)
        np.testing.assert_allclose(states.P[k - 1, :4, :4], Pr[-1], atol=1e-9, rtol=0)
        assert np.isfinite(info.nis[k - 1, 1])
    # Steps without an arrival report NaN NIS for the delayed sensor.
    no_arr = [k for k in range(1, N + 1) if k not in arrivals]
    assert np.all(np.isnan(np.asarray(info.nis)[np.array(no_arr) - 1, 1]))


def test_naive_mode_does_not_match_and_acquisition_mode_is_the_no_delay_kf():
    period, delay = 5, 5
    us, xs, sensors, sigmas, meas = _scenario(period, delay)
    arrs = arrival_arrays(meas, sensors, sigmas, N)
    naive = make_filter(
        "ekf", step_fn=linear_step, Q=Q_CV, sensors=sensors, mode="naive", draw_initial=False
    )
    fs0 = naive.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0))
    _, (_, st) = run_scan(naive, fs0, jnp.asarray(us), arrs, jax.random.key(1))
    worst = 0.0
    for k in _arrival_steps(sensors, meas):
        xr, _ = kf_reference(X0, P0, us, meas, sensors, sigmas, k, cutoff={"pos": k - delay})
        worst = max(worst, float(np.abs(np.asarray(st.x[k - 1, :2]) - xr[-1][:2]).max()))
    assert worst > 0.05  # fusing a 0.5 s old position fix as current is visibly wrong
    # acquisition mode with delay 0: the plain KF with everything fused at acquisition
    s0 = tuple(s._replace(delay_steps=0) for s in sensors)
    acq = make_filter(
        "ekf", step_fn=linear_step, Q=Q_CV, sensors=s0, mode="acquisition", draw_initial=False
    )
    arrs0 = arrival_arrays(meas, s0, sigmas, N)
    _, (_, st0) = run_scan(
        acq,
        acq.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0)),
        jnp.asarray(us),
        arrs0,
        jax.random.key(1),
    )
    xr, Pr = kf_reference(X0, P0, us, meas, sensors, sigmas, N)
    np.testing.assert_allclose(st0.x, np.array(xr), atol=1e-9)
    np.testing.assert_allclose(st0.P, np.array(Pr), atol=1e-9)


@pytest.mark.parametrize("variant", ["exact-r", "paper"])
def test_enkf_cloning_matches_kf_within_monte_carlo(variant):
    period, delay = 5, 5
    us, xs, sensors, sigmas, meas = _scenario(period, delay, seed=4)
    arrs = arrival_arrays(meas, sensors, sigmas, N)
    M, seeds = 4000, 6
    errs = {}
    for mode in ("clone", "naive"):
        filt = make_filter(
            "enkf",
            step_fn=linear_step,
            Q=Q_CV,
            sensors=sensors,
            mode=mode,
            particles=M,
            variant=variant,
        )

        def run(key, filt=filt):
            k0, k1 = jax.random.split(key)
            fs0 = filt.init(k0, jnp.asarray(X0), jnp.asarray(P0))
            return run_scan(filt, fs0, jnp.asarray(us), arrs, k1)[1][0]

        info = jax.jit(jax.vmap(run))(jax.random.split(jax.random.key(7), seeds))
        ks = _arrival_steps(sensors, meas)
        z = []
        for k in ks:
            xr, Pr = kf_reference(X0, P0, us, meas, sensors, sigmas, k, cutoff={"pos": k - delay})
            sd = np.sqrt(np.diag(Pr[-1]))
            # mean error in units of the posterior std: (seeds, 4)
            z.append((np.asarray(info.mean[:, k - 1]) - xr[-1]) / sd)
            if mode == "clone":
                ens_sd = np.asarray(info.std[:, k - 1]).mean(0)
                np.testing.assert_allclose(ens_sd, sd, rtol=0.1)
        errs[mode] = np.sqrt(np.mean(np.square(z)))
    # Sampling error of an M-member ensemble mean is ~ 1/sqrt(M) posterior std (x a few for
    # the accumulated analysis noise); naive fusion is off by a large fraction of a std.
    assert errs["clone"] < 6 / np.sqrt(M), errs
    assert errs["naive"] > 5 * errs["clone"], errs


def _clash(c, T, d, phase):
    """True when round-robin slot reuse over c slots overwrites a clone still waiting."""
    busy = {}
    for k in range(phase, phase + 40 * T + d + 1, T):
        s = ((k - phase) // T) % c
        if s in busy and busy[s] > k:  # still busy at the acquisition step
            return True
        busy[s] = k + d
    return False


def test_number_of_slots_is_sufficient_and_minimal():
    """Round robin slot j mod c, busy on [k_a, k_a + d): no overlap with c = ceil(d/T), some
    overlap with c - 1 (brute force over the schedule)."""
    for T, d, phase in itertools.product(range(1, 8), range(1, 20), range(3)):
        c = max_in_flight(Schedule(T, phase, d))
        assert c == int(np.ceil(d / T))

        assert not _clash(c, T, d, phase)
        if c > 1:
            assert _clash(c - 1, T, d, phase)
    assert max_in_flight(Schedule(10, 0, 0)) == 0
    # traced slot index matches the static formula
    sl = jax.jit(lambda k: slot_of(Schedule(3, 1, 0), k, 3))(jnp.arange(1, 30, 3))
    np.testing.assert_array_equal(sl, np.arange(10) % 3)


def test_clone_copies_state_and_cross_covariance_and_release_marginalises():
    st = gaussian.init(jnp.arange(4.0), jnp.diag(jnp.arange(1.0, 5.0)), n_slots=2)
    st = ekf.predict(st, jnp.ones(2), linear_step, jnp.asarray(Q_CV))
    c = gaussian.clone(st, 1)
    np.testing.assert_array_equal(c.x[8:], st.x[:4])
    np.testing.assert_allclose(c.P[8:, 8:], st.P[:4, :4])
    np.testing.assert_allclose(c.P[:4, 8:], st.P[:4, :4])
    assert bool(c.occupied[1]) and not bool(c.occupied[0])
    same = gaussian.clone(st, 1, jnp.asarray(False))
    np.testing.assert_array_equal(same.P, st.P)
    r = gaussian.release(c, 1)
    np.testing.assert_array_equal(r.P[:8, :8], c.P[:8, :8])
    assert np.all(np.asarray(r.P[8:]) == 0) and not bool(r.occupied[1])


def test_bad_configuration_raises_input_error():
    good = FusedSensor("gps", (0, 1), 100, 0, 10)
    with pytest.raises(InputError):
        make_filter("bogus", step_fn=linear_step, Q=Q_CV, sensors=(good,))
    with pytest.raises(InputError):
        make_filter("ekf", step_fn=linear_step, Q=Q_CV, sensors=(good,), mode="acquisition")
    with pytest.raises(InputError):
        make_filter("ekf", step_fn=linear_step, Q=Q_CV, sensors=(good._replace(period_steps=0),))
    with pytest.raises(InputError):
        make_filter("ekf", step_fn=linear_step, Q=Q_CV, sensors=(good._replace(idx=(0, 9)),))
    with pytest.raises(InputError):
        make_filter("enkf", step_fn=linear_step, Q=Q_CV, sensors=(good,), variant="bogus")
