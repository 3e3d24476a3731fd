#!/usr/bin/env python3
"""Reference vectors for planner/src/bspline.rs, made with scipy.interpolate.BSpline.

For several control-point sets on clamped uniform cubic knots this writes the knots, the
control points, and p(s), p'(s), p''(s) at many parameters (including every knot), plus the
arc length (scipy.integrate.quad of |p'|) and control points interpolated at the Greville
abscissae by scipy.interpolate.make_interp_spline with the same knots.

    python3 planner/scripts/gen_bspline_vectors.py > planner/tests/data/bspline_scipy.json

Needs numpy and scipy (pip install numpy scipy). CI does not run it; the output is committed.
"""
import json
import sys

import numpy as np
import scipy
from scipy.integrate import quad
from scipy.interpolate import BSpline, make_interp_spline


def clamped_uniform(n):
    spans = n - 3
    inner = [j / spans for j in range(1, spans)]
    return np.array([0.0] * 4 + inner + [1.0] * 4)


def greville(t, n):
    return np.array([(t[i + 1] + t[i + 2] + t[i + 3]) / 3.0 for i in range(n)])


def case(name, ctrl, via):
    ctrl = np.asarray(ctrl, dtype=float)
    n = len(ctrl)
    t = clamped_uniform(n)
    spl = BSpline(t, ctrl, 3)
    d1, d2 = spl.derivative(1), spl.derivative(2)
    s = np.unique(np.concatenate([np.linspace(0.0, 1.0, 101), t, [1e-9, 1 - 1e-9, 0.123456789]]))
    length = 0.0
    for a, b in zip(t[3:n], t[4 : n + 1]):
        v, _ = quad(lambda x: float(np.linalg.norm(d1(x))), a, b, epsabs=1e-14, epsrel=1e-14, limit=200)
        length += v
    via = np.asarray(via, dtype=float)
    g = greville(t, n)
    interp = make_interp_spline(g, via, k=3, t=t)
    return {
        "name": name,
        "knots": t.tolist(),
        "control_points": ctrl.tolist(),
        "s": s.tolist(),
        "p": spl(s).tolist(),
        "dp": d1(s).tolist(),
        "ddp": d2(s).tolist(),
        "arc_length": length,
        "greville": g.tolist(),
        "via_points": via.tolist(),
        "interpolated_control_points": interp.c.tolist(),
    }


def main():
    rng = np.random.default_rng(20231118)
    fig6 = [
        [0.40, -0.30, 0.30],
        [0.50, -0.25, 0.30],
        [0.55, -0.12, 0.30],
        [0.55, 0.00, 0.30],
        [0.55, 0.12, 0.30],
        [0.50, 0.25, 0.30],
        [0.40, 0.30, 0.30],
    ]
    cases = [case("figure6", fig6, fig6)]
    for n in (4, 5, 9, 16):
        ctrl = rng.uniform(-0.6, 0.6, size=(n, 3))
        via = rng.uniform(-0.6, 0.6, size=(n, 3))
        cases.append(case(f"random_n{n}", ctrl, via))
    json.dump({"generator": f"scipy {scipy.__version__}, numpy {np.__version__}", "cases": cases}, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
