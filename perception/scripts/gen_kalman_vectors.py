#!/usr/bin/env python3
"""Reference vectors for perception/src/kalman.rs, made with filterpy's KalmanFilter.

Constant-velocity (6 states) and constant-acceleration (9 states) models, state order
[px, py, pz, vx, vy, vz(, ax, ay, az)], process noise from
filterpy.common.Q_continuous_white_noise(order_by_dim=False), position measurements with a
full (rotated) covariance, irregular time steps. After every predict + update the state and the
covariance are recorded, and the state filterpy predicts `lead` seconds ahead of it (what the
tracker reports at a later `now`: position and velocity together).

    python3 perception/scripts/gen_kalman_vectors.py > perception/tests/data/kalman_filterpy.json

Needs numpy and filterpy (pip install numpy filterpy). CI does not run it; the output is
committed.
"""
import copy
import json
import sys
from math import factorial

import filterpy
import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter


def transition(dim, dt):
    blocks = dim // 3
    f = np.eye(dim)
    for r in range(blocks):
        for c in range(r + 1, blocks):
            k = c - r
            f[3 * r : 3 * r + 3, 3 * c : 3 * c + 3] = np.eye(3) * dt**k / factorial(k)
    return f


def case(name, dim, q, seed):
    rng = np.random.default_rng(seed)
    lead_rng = np.random.default_rng(seed + 100)  # a stream of its own: the steps stay as before
    kf = KalmanFilter(dim_x=dim, dim_z=3)
    kf.H = np.hstack([np.eye(3), np.zeros((3, dim - 3))])
    a = rng.normal(size=(3, 3))
    rot, _ = np.linalg.qr(a)
    r = rot @ np.diag([0.003**2, 0.003**2, 0.006**2]) @ rot.T
    kf.R = r
    kf.x = rng.normal(scale=0.2, size=(dim, 1))
    kf.P = np.eye(dim) * 0.05 + np.diag(rng.uniform(0.0, 0.05, size=dim))
    x0, p0 = kf.x.copy(), kf.P.copy()
    steps = []
    truth = rng.normal(scale=0.3, size=3)
    for _ in range(40):
        dt = float(rng.uniform(0.01, 0.06))
        kf.F = transition(dim, dt)
        kf.Q = Q_continuous_white_noise(dim=dim // 3, dt=dt, spectral_density=q, block_size=3, order_by_dim=False)
        kf.predict()
        truth = truth + rng.normal(scale=0.02, size=3)
        z = truth + rng.multivariate_normal(np.zeros(3), r)
        kf.update(z.reshape(3, 1))
        lead = float(lead_rng.uniform(0.0, 0.05))
        ahead = copy.deepcopy(kf)
        ahead.F = transition(dim, lead)
        ahead.Q = Q_continuous_white_noise(dim=dim // 3, dt=lead, spectral_density=q, block_size=3, order_by_dim=False)
        ahead.predict()
        steps.append(
            {
                "dt": dt,
                "z": z.tolist(),
                "x": kf.x.ravel().tolist(),
                "p": kf.P.tolist(),
                "lead": lead,
                "x_ahead": ahead.x.ravel().tolist(),
            }
        )
    return {
        "name": name,
        "dim": dim,
        "q": q,
        "r": r.tolist(),
        "x0": x0.ravel().tolist(),
        "p0": p0.tolist(),
        "steps": steps,
    }


def main():
    cases = [case("cv", 6, 5.0, 1), case("ca", 9, 200.0, 2)]
    json.dump({"generator": f"filterpy {filterpy.__version__}, numpy {np.__version__}", "cases": cases}, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
