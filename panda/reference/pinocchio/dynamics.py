#!/usr/bin/env python3
"""Test vectors for `panda::dynamics` from pinocchio's composite-rigid-body algorithm.

The Panda is built here, independently of the Rust code, as a pinocchio model: seven revolute
joints placed by the modified DH table (Rot_x(alpha) Trans_x(a) Trans_z(d), then Rot_z(q)),
each link's inertia (Gaz et al., RA-L 2019, supplementary tables VIII and IX: mass, centre of
mass in the link's frame, inertia about the centre of mass) on its joint, and the Franka Hand
(0.73 kg, centre of mass (-0.01, 0, 0.03) m, inertia diag(0.001, 0.0025, 0.0017)) on the
flange 0.107 m along joint 7's z axis. `pinocchio.crba` gives M(q) at 200 random
configurations inside the joint limits (seed 7).

    pip install pin==4.1.0 numpy
    python3 panda/reference/pinocchio/dynamics.py > panda/tests/data/dynamics_pinocchio.json
"""
import json
import math

import numpy as np
import pinocchio as pin

A = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
D = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
ALPHA = [0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]
FLANGE = 0.107
Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
MASS = [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 7.35522e-01]
COM = [
    [3.875e-03, 2.081e-03, 0.0],
    [-3.141e-03, -2.872e-02, 3.495e-03],
    [2.7518e-02, 3.9252e-02, -6.6502e-02],
    [-5.317e-02, 1.04419e-01, 2.7454e-02],
    [-1.1953e-02, 4.1065e-02, -3.8437e-02],
    [6.0149e-02, -1.4117e-02, -1.0517e-02],
    [1.0517e-02, -4.252e-03, 6.1597e-02],
]
# xx, xy, xz, yy, yz, zz about the centre of mass.
INERTIA = [
    [7.0337e-01, -1.3900e-04, 6.7720e-03, 7.0661e-01, 1.9169e-02, 9.1170e-03],
    [7.9620e-03, -3.9250e-03, 1.0254e-02, 2.8110e-02, 7.0400e-04, 2.5995e-02],
    [3.7242e-02, -4.7610e-03, -1.1396e-02, 3.6155e-02, -1.2805e-02, 1.0830e-02],
    [2.5853e-02, 7.7960e-03, -1.3320e-03, 1.9552e-02, 8.6410e-03, 2.8323e-02],
    [3.5549e-02, -2.1170e-03, -4.0370e-03, 2.9474e-02, 2.2900e-04, 8.6270e-03],
    [1.9640e-03, 1.0900e-04, -1.1580e-03, 4.3540e-03, 3.4100e-04, 5.4330e-03],
    [1.2516e-02, -4.2800e-04, -1.1960e-03, 1.0027e-02, -7.4100e-04, 4.8150e-03],
]
HAND = (0.73, [-0.01, 0.0, 0.03], [0.001, 0.0, 0.0, 0.0025, 0.0, 0.0017])


def tensor(v):
    xx, xy, xz, yy, yz, zz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def build():
    model = pin.Model()
    parent = 0
    for i in range(7):
        place = pin.SE3(pin.utils.rotate("x", ALPHA[i]), np.array([A[i], 0.0, 0.0])) * pin.SE3(
            np.eye(3), np.array([0.0, 0.0, D[i]])
        )
        parent = model.addJoint(parent, pin.JointModelRZ(), place, f"joint{i + 1}")
        model.appendBodyToJoint(
            parent, pin.Inertia(MASS[i], np.array(COM[i]), tensor(INERTIA[i])), pin.SE3.Identity()
        )
    m, c, i = HAND
    flange = pin.SE3(np.eye(3), np.array([0.0, 0.0, FLANGE]))
    model.appendBodyToJoint(parent, pin.Inertia(m, np.array(c), tensor(i)), flange)
    return model


def main():
    model = build()
    data = model.createData()
    rng = np.random.default_rng(7)
    cases = []
    for _ in range(200):
        q = np.array([rng.uniform(lo, hi) for lo, hi in zip(Q_MIN, Q_MAX)])
        mm = pin.crba(model, data, q)
        mm = np.triu(mm) + np.triu(mm, 1).T
        cases.append({"q": q.tolist(), "mass_matrix": mm.flatten().tolist()})
    print(json.dumps({"generator": f"pinocchio {pin.__version__} crba", "cases": cases}))


if __name__ == "__main__":
    main()
