"""Integer-clock schedules: exact acquisition/arrival steps and load-time rejection."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from urbannav.errors import InputError
from urbannav.sensors import schedule
from urbannav.sensors.schedule import Schedule

N = 2000  # Table 7: 20 s at dt = 0.01 s


@pytest.mark.parametrize(
    "rate, delay, period, dsteps",
    [
        (1.0, 0.1, 100, 10),
        (6.67, 0.15, 15, 15),
        (100.0, 0.0, 1, 0),
        (50.0, 0.0, 2, 0),
        (0.25, 4.0, 400, 400),
    ],
    ids=["gps", "vision", "ahrs", "ads", "lte"],
)
def test_table4_steps_exact(rate, delay, period, dsteps):
    s = schedule.from_seconds(rate_hz=rate, delay_s=delay, dt_s=0.01)
    assert s == Schedule(period, 0, dsteps)
    # independent truth: acquisition times n / rate_hz, rounded onto the 0.01 s grid
    t_acq = np.arange(0, 20.0, 1.0 / rate)
    k_acq = np.round(t_acq / 0.01).astype(int)
    if rate == 6.67:  # 1/6.67 s is 14.993 steps: the sensor is meant to fire every 0.15 s
        k_acq = np.arange(0, N, 15)
    k_arr = k_acq + round(delay / 0.01)
    np.testing.assert_array_equal(schedule.acquisition_steps(s, N), k_acq[k_acq < N])
    np.testing.assert_array_equal(schedule.arrival_steps(s, N), k_arr[k_arr < N])
    # the jit predicates agree step by step
    ks = jnp.arange(N)
    acq = jax.jit(lambda k: schedule.is_acquisition(s, k))(ks)
    arr = jax.jit(lambda k: schedule.is_arrival(s, k))(ks)
    np.testing.assert_array_equal(np.flatnonzero(acq), k_acq[k_acq < N])
    np.testing.assert_array_equal(np.flatnonzero(arr), k_arr[k_arr < N])


def test_lte_first_arrival_at_4s_and_phase():
    s = schedule.from_seconds(rate_hz=0.25, delay_s=4.0, dt_s=0.01)
    assert schedule.arrival_steps(s, N).tolist() == [400, 800, 1200, 1600]
    s1 = schedule.from_seconds(rate_hz=0.25, delay_s=4.0, phase_s=1.0, dt_s=0.01)
    assert schedule.arrival_steps(s1, N).tolist() == [500, 900, 1300, 1700]
    assert schedule.acquisition_steps(s1, N).tolist() == [100, 500, 900, 1300, 1700]


def test_predicates_inside_scan():
    s = Schedule(15, 3, 15)

    def body(c, k):
        return c + schedule.is_arrival(s, k).astype(jnp.int32), None

    total, _ = jax.lax.scan(body, jnp.int32(0), jnp.arange(N))
    assert int(total) == len(schedule.arrival_steps(s, N))


@settings(max_examples=60, deadline=None)
@given(
    period=st.integers(1, 500),
    phase=st.integers(0, 500),
    delay=st.integers(0, 900),
    n=st.integers(0, 3000),
)
def test_helpers_match_predicates(period, phase, delay, n):
    s = Schedule(period, phase, delay)
    ks = np.arange(n)
    acq = np.asarray(schedule.is_acquisition(s, ks)) if n else np.zeros(0, bool)
    arr = np.asarray(schedule.is_arrival(s, ks)) if n else np.zeros(0, bool)
    np.testing.assert_array_equal(np.flatnonzero(acq), schedule.acquisition_steps(s, n))
    np.testing.assert_array_equal(np.flatnonzero(arr), schedule.arrival_steps(s, n))
    # every arrival is its acquisition step + delay
    np.testing.assert_array_equal(
        schedule.arrival_steps(s, n),
        [k + delay for k in schedule.acquisition_steps(s, n) if k + delay < n],
    )


@pytest.mark.parametrize(
    "period, delay, expect", [(100, 10, 1), (400, 400, 1), (2, 5, 3), (1, 0, 0)]
)
def test_max_in_flight(period, delay, expect):
    s = Schedule(period, 0, delay)
    n = 5000
    acq = schedule.acquisition_steps(s, n)
    # brute force: after step k's arrivals are fused and its acquisition taken
    worst = max(int(np.sum((acq <= k) & (acq + delay > k))) for k in range(0, 1000))
    assert schedule.max_in_flight(s) == worst == expect


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(rate_hz=3.0, delay_s=0.0), "sensors.gps.rate_hz"),  # 33.33 steps
        (dict(rate_hz=6.6, delay_s=0.0), "sensors.gps.rate_hz"),  # 15.15 steps
        (dict(rate_hz=1.0, delay_s=0.105), "sensors.gps.delay_s"),
        (dict(rate_hz=1.0, delay_s=0.0, phase_s=0.005), "sensors.gps.phase_s"),
        (dict(rate_hz=0.0, delay_s=0.0), "sensors.gps.rate_hz"),
        (dict(rate_hz=-1.0, delay_s=0.0), "sensors.gps.rate_hz"),
        (dict(rate_hz=float("nan"), delay_s=0.0), "sensors.gps.rate_hz"),
        (dict(rate_hz=float("inf"), delay_s=0.0), "sensors.gps.rate_hz"),
        (dict(rate_hz=1.0, delay_s=-0.1), "sensors.gps.delay_s"),
        (dict(rate_hz=1.0, delay_s=float("nan")), "sensors.gps.delay_s"),
        (dict(rate_hz=1.0, delay_s=0.0, phase_s=-1.0), "sensors.gps.phase_s"),
        (dict(rate_hz=200.0, delay_s=0.0), "sensors.gps.rate_hz"),  # faster than 1/dt
        (dict(rate_hz="fast", delay_s=0.0), "sensors.gps.rate_hz"),
    ],
)
def test_bad_values_rejected_with_field(kw, field):
    with pytest.raises(InputError) as ei:
        schedule.from_seconds(dt_s=0.01, field_prefix="sensors.gps", **kw)
    assert ei.value.field == field
    assert field in ei.value.one_line()


def test_round_to_steps():
    s = schedule.from_seconds(rate_hz=3.0, delay_s=0.104, dt_s=0.01, round_to_steps=True)
    assert s == Schedule(33, 0, 10)
    s = schedule.from_seconds(rate_hz=500.0, delay_s=0.0, dt_s=0.01, round_to_steps=True)
    assert s.period_steps == 1


def test_tolerance_boundary():
    # 0.1 % of the period is accepted, 0.2 % is not
    assert schedule.from_seconds(rate_hz=1 / 1.0009, delay_s=0, dt_s=0.01).period_steps == 100
    with pytest.raises(InputError):
        schedule.from_seconds(rate_hz=1 / 1.002, delay_s=0, dt_s=0.01)
    with pytest.raises(InputError) as ei:
        schedule.from_seconds(rate_hz=1.0, delay_s=0, dt_s=0.0)
    assert ei.value.field == "dt_s"
