"""An independent NumPy error-state EKF (the tests' reference for the INS), with stochastic
cloning: written from Groves 2013 ch. 14 / Sola 2017 with SciPy rotations, its own trapezoid
mechanisation, F and G, Van Loan with scipy.linalg.expm (or I + F dt), Joseph update,
injection and reset (G_r = I + [dtheta/2 x] on each attitude block). A clone is a copy of the
nominal (p, v, R, b_a, b_g) and of the current block's rows and columns of P (Roumeliotis &
Burdick 2002); predict moves the current block only (P_cc <- Phi P_cc Phi^T + Qd, P_cs <- Phi
P_cs)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.spatial.transform import Rotation

G = 9.81


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class NumpyEsEkf:
    """Error-state EKF written from Groves 2013 ch. 14 / Sola 2017 with SciPy rotations: its
    own trapezoid mechanisation, F and G, Van Loan with scipy.linalg.expm (or I + F dt), Joseph
    update, injection and reset (G_r = I + [dtheta/2 x] on the attitude block)."""

    def __init__(self, spec, p, v, R, P0, f0, w0, exact, n_slots=0):
        self.p, self.v, self.R = np.array(p, float), np.array(v, float), R
        self.clones = [None] * n_slots
        self.ba, self.bg = np.zeros(3), np.zeros(3)
        self.P = np.zeros((15 * (1 + n_slots),) * 2)
        self.P[:15, :15] = np.array(P0, float)
        self.f_prev, self.w_prev = np.array(f0), np.array(w0)
        self.Ta = np.asarray(spec.accel_bias_corr_time_s)
        self.Tg = np.asarray(spec.gyro_bias_corr_time_s)
        self.Qc = np.diag(
            np.concatenate(
                [
                    np.square(spec.accel_noise_density_mps2_rthz),
                    np.square(spec.gyro_noise_density_rps_rthz),
                    2 * np.square(spec.accel_bias_instability_mps2) / self.Ta
                    + np.square(spec.accel_random_walk_mps2_rts),
                    2 * np.square(spec.gyro_bias_instability_rps) / self.Tg
                    + np.square(spec.gyro_rate_random_walk_rps_rts),
                ]
            )
        )
        self.exact = exact

    def predict(self, f1, w1, dt):
        ba1 = np.exp(-dt / self.Ta) * self.ba
        bg1 = np.exp(-dt / self.Tg) * self.bg
        fk, wk = self.f_prev - self.ba, self.w_prev - self.bg
        fk1, wk1 = f1 - ba1, w1 - bg1
        C = self.R.as_matrix()
        R1 = self.R * Rotation.from_rotvec(0.5 * (wk + wk1) * dt)
        v1 = self.v + 0.5 * (self.R.apply(fk) + R1.apply(fk1)) * dt + np.array([0, 0, G]) * dt
        p1 = self.p + 0.5 * (self.v + v1) * dt
        F = np.zeros((15, 15))
        F[0:3, 3:6] = np.eye(3)
        F[3:6, 6:9] = -skew(C @ fk)
        F[3:6, 9:12] = -C
        F[6:9, 12:15] = -C
        F[9:12, 9:12] = -np.diag(1 / self.Ta)
        F[12:15, 12:15] = -np.diag(1 / self.Tg)
        Gm = np.zeros((15, 12))
        Gm[3:6, 0:3] = -C
        Gm[6:9, 3:6] = -C
        Gm[9:15, 6:12] = np.eye(6)
        gqg = Gm @ self.Qc @ Gm.T
        if self.exact:
            M = scipy.linalg.expm(np.block([[-F, gqg], [np.zeros((15, 15)), F.T]]) * dt)
            phi = M[15:, 15:].T
            qd = phi @ M[:15, 15:]
            qd = 0.5 * (qd + qd.T)
        else:
            phi, qd = np.eye(15) + F * dt, gqg * dt
        P = self.P.copy()
        P[:15, :] = phi @ P[:15, :]
        P[:, :15] = P[:, :15] @ phi.T
        P[:15, :15] += qd
        self.P = 0.5 * (P + P.T)
        self.p, self.v, self.R, self.ba, self.bg = p1, v1, R1, ba1, bg1
        self.f_prev, self.w_prev = np.array(f1), np.array(w1)

    def update(self, z, h, H, R, block=0):
        """Fuse ``z`` with prediction ``h`` and Jacobian ``H (m, 15)`` of block ``block`` (0:
        the current state, 1 + s: clone s)."""
        n = self.P.shape[0]
        Hf = np.zeros((len(z), n))
        Hf[:, 15 * block : 15 * (block + 1)] = H
        nu = z - h
        S = Hf @ self.P @ Hf.T + R
        K = self.P @ Hf.T @ np.linalg.inv(S)
        dx = K @ nu
        A = np.eye(n) - K @ Hf
        P = A @ self.P @ A.T + K @ R @ K.T
        Gr = np.eye(n)
        for b in range(n // 15):
            d = dx[15 * b : 15 * (b + 1)]
            if b == 0:
                self.p, self.v = self.p + d[0:3], self.v + d[3:6]
                self.R = Rotation.from_rotvec(d[6:9]) * self.R
                self.ba, self.bg = self.ba + d[9:12], self.bg + d[12:15]
            elif self.clones[b - 1] is not None:
                p, v, Rc, ba, bg = self.clones[b - 1]
                self.clones[b - 1] = (p + d[0:3], v + d[3:6], Rotation.from_rotvec(d[6:9]) * Rc,
                                      ba + d[9:12], bg + d[12:15])  # fmt: skip
            o = 15 * b + 6
            Gr[o : o + 3, o : o + 3] += 0.5 * skew(d[6:9])
        self.P = Gr @ (0.5 * (P + P.T)) @ Gr.T
        return nu, float(nu @ np.linalg.solve(S, nu))

    def clone(self, s):
        """Copy the current nominal and block into slot ``s``."""
        self.clones[s] = (self.p.copy(), self.v.copy(), self.R, self.ba.copy(), self.bg.copy())
        o = 15 * (1 + s)
        self.P[o : o + 15, :] = self.P[:15, :]
        self.P[:, o : o + 15] = self.P[:, :15]

    def release(self, s):
        o = 15 * (1 + s)
        self.P[o : o + 15, :] = 0.0
        self.P[:, o : o + 15] = 0.0
        self.clones[s] = None

    def position(self, lever_b):
        l_n = self.R.apply(lever_b)
        H = np.zeros((3, 15))
        H[:, 0:3] = np.eye(3)
        H[:, 6:9] = -skew(l_n)
        return self.p + l_n, H
