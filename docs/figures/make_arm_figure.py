#!/usr/bin/env python3
"""The whole-arm figure of docs/results.md (needs matplotlib and a release hrc).

    cargo build --release -p launch --bin hrc
    python3 docs/figures/make_arm_figure.py         # writes docs/figures/arm_forearm_sweep.svg

Scenario 30 (a hand beside the forearm, 0.34 m from the flange) with the whole-arm rule on
(shipped) and off (`--set avoidance.arm=0`): the gap between the hand's sphere and the arm's
capsules, the hand-to-flange distance, and alpha over time.
"""
import csv, os, subprocess, tempfile

import matplotlib

matplotlib.use("svg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
HRC = os.environ.get("HRC", os.path.join(ROOT, "target", "release", "hrc"))
OUT = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(ROOT, "sim_robot", "scenarios", "30_arm_forearm_sweep.toml")
plt.rcParams.update({"svg.hashsalt": "hrc", "font.size": 9})


def trace(extra):
    d = tempfile.mkdtemp(prefix="hrc_arm_fig_")
    subprocess.run([HRC, "sim", "--scenario", SCENARIO, "--out", d] + extra, check=True,
                   capture_output=True)
    return list(csv.DictReader(open(os.path.join(d, "trace.csv"))))


def series(rows):
    t, gap, flange, alpha = [], [], [], []
    for r in rows:
        if not r["arm_gap"]:
            continue
        t.append(float(r["t"]))
        gap.append(float(r["arm_gap"]))
        ee = [float(r[f"ee_{k}"]) for k in "xyz"]
        h = [float(r[f"hand_{k}"]) for k in "xyz"]
        flange.append(sum((a - b) ** 2 for a, b in zip(ee, h)) ** 0.5)
        alpha.append(float(r["alpha"]))
    return t, gap, flange, alpha


def main():
    on, off = series(trace([])), series(trace(["--set", "avoidance.arm=0"]))
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(6.4, 4.6), sharex=True)
    for (t, gap, flange, _), style, name in [(on, "-", "arm rule on"), (off, "--", "arm rule off")]:
        ax.plot(t, gap, style, color="C0", label=f"hand to arm (gap), {name}")
        ax.plot(t, flange, style, color="C1", label=f"hand to flange, {name}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("distance (m)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper center", ncol=2)
    ax.set_title("30_arm_forearm_sweep: a hand beside the forearm")
    bx.plot(on[0], on[3], "-", color="C2", label="alpha, arm rule on")
    bx.plot(off[0], off[3], "--", color="C2", label="alpha, arm rule off")
    bx.set_xlabel("time (s)")
    bx.set_ylabel("alpha")
    bx.grid(True, lw=0.3)
    bx.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    path = os.path.join(OUT, "arm_forearm_sweep.svg")
    fig.savefig(path)
    print(f"wrote {path}; min gap on {min(on[1]):.3f} m, off {min(off[1]):.3f} m; "
          f"min flange distance on {min(on[2]):.3f} m, off {min(off[2]):.3f} m")


if __name__ == "__main__":
    main()
