"""Fixed-step classical Runge-Kutta (RK4) integration with the input held over the step."""

from __future__ import annotations


def rk4_step(fun, x, u, dt, *args):
    """One RK4 step ``x_{k+1} = x_k + dt/6 (k1 + 2 k2 + 2 k3 + k4)`` (local error O(dt^5)).

    ``k1 = f(x, u, *args)``, ``k2 = f(x + dt/2 k1, u, ...)``, ``k3 = f(x + dt/2 k2, u, ...)``,
    ``k4 = f(x + dt k3, u, ...)``. ``u`` is held constant (zero-order hold). ``x`` may have any
    shape ``fun`` accepts; for batches pass a vmapped ``fun`` or vmap this function.
    """
    half = 0.5 * dt
    k1 = fun(x, u, *args)
    k2 = fun(x + half * k1, u, *args)
    k3 = fun(x + half * k2, u, *args)
    k4 = fun(x + dt * k3, u, *args)
    return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
