#!/usr/bin/env python3
"""Reference vectors for the left-right HMM's forward filter (planner/src/hmm.rs).

Seven Gaussian components along a 0.75 m path (2-3 cm deviations, as the planner's GMM), and
observations drawn in a +-1 m box around the path: far from every component, so that the log
emissions differ by thousands of nats and a filter in linear space underflows. Five passes of
12 steps (the belief restarts on the first state at each). The exact
forward step is done in log space with logsumexp:

    log pred_j = logsumexp(log b_j + log(1 - p), log b_{j-1} + log p)     (last state absorbing)
    log b'_j   = log pred_j + le_j - logsumexp_k(log pred_k + le_k)

The recorded posterior is exp(log b'). Also recorded: the state the planner's rule picks (the
most probable state, never behind the previous one).

    python3 planner/scripts/gen_hmm_vectors.py > planner/tests/data/hmm_forward.json

Needs numpy and scipy (pip install numpy scipy). CI does not run it; the output is committed.
"""
import json
import sys

import numpy as np
import scipy
from scipy.special import logsumexp
from scipy.stats import multivariate_normal


def main():
    rng = np.random.default_rng(1)
    n, p_adv, steps = 7, 0.2, 60
    s = np.linspace(0.0, 1.0, n)
    means = np.stack([0.40 + 0.15 * np.sin(np.pi * s), -0.30 + 0.60 * s, np.full(n, 0.30)], axis=1)
    covs = []
    for _ in range(n):
        a = rng.normal(size=(3, 3))
        rot, _ = np.linalg.qr(a)
        covs.append(rot @ np.diag(rng.uniform(0.02, 0.03, size=3) ** 2) @ rot.T)
    centre = means.mean(axis=0)
    log_b = np.full(n, -np.inf)
    log_b[0] = 0.0
    state = 0
    out = []
    underflows = 0
    for k in range(steps):
        reset = k % 12 == 0
        if reset:  # a new pass: pi_1 = 1
            log_b = np.full(n, -np.inf)
            log_b[0] = 0.0
            state = 0
        x = centre + rng.uniform(-1.0, 1.0, size=3)
        le = np.array([multivariate_normal.logpdf(x, means[j], covs[j]) for j in range(n)])
        stay = np.full(n, np.log1p(-p_adv))
        stay[-1] = 0.0
        log_pred = log_b + stay
        log_pred[1:] = np.logaddexp(log_pred[1:], log_b[:-1] + np.log(p_adv))
        joint = log_pred + le
        log_b = joint - logsumexp(joint)
        post = np.exp(log_b)
        # Would the old normalisation (by the largest emission over all states) underflow?
        naive = np.exp(log_pred) * np.exp(le - le.max())
        underflows += int(naive.sum() == 0.0)
        best = state
        for j in range(state, n):
            if post[j] > post[best]:
                best = j
        state = best
        out.append({"reset": reset, "x": x.tolist(), "log_emission": le.tolist(), "posterior": post.tolist(), "state": state})
    json.dump(
        {
            "generator": f"numpy {np.__version__}, scipy {scipy.__version__}",
            "advance_probability": p_adv,
            "steps_where_linear_normalisation_underflows": underflows,
            "steps": out,
        },
        sys.stdout,
        indent=1,
    )
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
