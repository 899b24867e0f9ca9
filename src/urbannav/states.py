"""State and input layout of the paper's aircraft (Eqs. 1-2) and the LQR feedback order (Table C1).

x = [x_N, x_E, h, V_T, alpha, beta, phi, theta, psi, p, q, r]   (Eq. 1), shape (12,)
u = [delta_a, delta_e, delta_r, F_T]                             (Eq. 2), shape (4,)

Units: metres, m/s, radians, rad/s; control surfaces in radians, thrust in newtons.
"""

from __future__ import annotations

STATE_NAMES: tuple[str, ...] = (
    "x_N",
    "x_E",
    "h",
    "V_T",
    "alpha",
    "beta",
    "phi",
    "theta",
    "psi",
    "p",
    "q",
    "r",
)
INPUT_NAMES: tuple[str, ...] = ("delta_a", "delta_e", "delta_r", "F_T")

N_STATES = len(STATE_NAMES)
N_INPUTS = len(INPUT_NAMES)

STATE_INDEX: dict[str, int] = {n: i for i, n in enumerate(STATE_NAMES)}
INPUT_INDEX: dict[str, int] = {n: i for i, n in enumerate(INPUT_NAMES)}

XN, XE, H, VT, ALPHA, BETA, PHI, THETA, PSI, P, Q, R = range(12)

#: Column order of the paper's LQR gain table (Table C1): x_N is not fed back.
FEEDBACK_STATES: tuple[str, ...] = (
    "h",
    "V_T",
    "alpha",
    "theta",
    "q",
    "beta",
    "x_E",
    "phi",
    "psi",
    "p",
    "r",
)
FEEDBACK_INDEX: tuple[int, ...] = tuple(STATE_INDEX[n] for n in FEEDBACK_STATES)

#: States that are angles (wrapped to (-pi, pi] when differenced).
ANGLE_STATES: tuple[str, ...] = ("alpha", "beta", "phi", "theta", "psi")
