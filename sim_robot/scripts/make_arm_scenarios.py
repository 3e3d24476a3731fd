#!/usr/bin/env python3
"""Write the whole-arm scenarios of the default suite (sim_robot/scenarios/30_*.toml ...
35_*.toml): a hand beside the forearm, the elbow, under the forearm, at the wrist and beside the
upper arm, where the arm would sweep into it if the robot did not react, and a hand reaching
across above the arm. The flange stays 0.2-0.5 m away, so the flange-only figures see little.

The hands come from the operator's side (+x, or from the side for 35) and hold where the arm is
not when they arrive (0.06-0.15 m of gap between the hand's 0.04 m sphere and the capsules) but
where the default task's arm, unreacting, sweeps through it later (gap down to -0.03 to -0.11 m):
checked against the joints of a hand-free run (`hrc sim --scenario 01_absent.toml --out DIR`,
trace.csv's q1..q7) with the capsules of `panda::arm`.
    python3 sim_robot/scripts/make_arm_scenarios.py sim_robot/scenarios
"""
import sys
from pathlib import Path

from make_hard_scenarios import TASK  # the default task, shared with the harder half

# name, description, seed, [t, x, y, z] waypoints (base frame), tremor amplitude (m)
SCENARIOS = [
    ("30_arm_forearm_sweep", "arm-forearm-sweep",
     "The hand holds beside the forearm, above the path's middle, where the forearm sweeps as the robot moves to the far end; the flange stays 0.34 m away.",
     30, [[0.5, 0.95, 0.13, 0.70], [1.5, 0.25, 0.10, 0.55], [4.5, 0.25, 0.10, 0.55], [5.5, 0.95, 0.13, 0.70]], 0.006),
    ("31_arm_elbow_side", "arm-elbow-side",
     "The hand holds beside the elbow and the top of the forearm in the first pass; the flange stays 0.30 m away.",
     31, [[0.5, 0.95, 0.26, 0.70], [1.5, 0.15, 0.20, 0.55], [4.5, 0.15, 0.20, 0.55], [5.5, 0.95, 0.26, 0.70]], 0.006),
    ("32_arm_under_forearm", "arm-under-forearm",
     "The hand holds under the forearm, between the base and the path, in the backward pass.",
     32, [[5.5, 0.95, -0.13, 0.50], [6.5, 0.30, -0.10, 0.45], [9.5, 0.30, -0.10, 0.45], [10.5, 0.95, -0.13, 0.50]], 0.005),
    ("33_arm_wrist_side", "arm-wrist-side",
     "The hand holds beside the wrist, 15 cm above the path, in the third pass.",
     33, [[10.5, 0.95, 0.13, 0.55], [11.5, 0.40, 0.10, 0.45], [14.5, 0.40, 0.10, 0.45], [15.5, 0.95, 0.13, 0.55]], 0.005),
    ("34_arm_reach_across_above", "arm-reach-across-above",
     "The hand reaches across above the arm at 0.68 m, 1.5 cm over the elbow of an unreacting arm, while the flange is 0.45 m away.",
     34, [[2.0, 0.30, 0.55, 0.68], [4.0, 0.30, -0.45, 0.68], [5.0, 0.95, -0.45, 0.68]], None),
    ("35_arm_elbow_from_side", "arm-elbow-from-side",
     "A hand from the robot's side holds beside the elbow and the upper arm in the last pass.",
     35, [[15.5, 0.20, -0.60, 0.60], [16.7, 0.20, -0.22, 0.58], [19.5, 0.20, -0.22, 0.58], [20.5, 0.20, -0.60, 0.60]], 0.006),
]


def toml(name, desc, seed, points, tremor):
    pts = ",\n".join(f"    [{', '.join(str(v) for v in p)}]" for p in points)
    lines = [
        f'name = "{name}"',
        f'description = "{desc}"',
        f"seed = {seed}",
        "max_duration_s = 60.0",
        "completion_budget_s = 15.0",
        "",
        TASK,
        "[hand]",
        'motion = "waypoints"',
        f"points = [\n{pts},\n]",
    ]
    if tremor:
        lines += ["", "[hand_tremor]", f"amplitude_m = {tremor}", f"seed = {seed}"]
    return "\n".join(lines) + "\n"


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "sim_robot/scenarios")
    for stem, name, desc, seed, points, tremor in SCENARIOS:
        (out / f"{stem}.toml").write_text(toml(name, desc, seed, points, tremor))


if __name__ == "__main__":
    main()
