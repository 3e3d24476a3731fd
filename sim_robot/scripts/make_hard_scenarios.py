#!/usr/bin/env python3
"""Write the harder half of the default suite (sim_robot/scenarios/15_*.toml ... 29_*.toml).

Fast reaches from the operator's side (away from the robot's base: a hand cannot come through
the arm), from above, below and along the path, in both pass directions, darts onto a still robot
(at the start and at the end of a pass, where the minimum-jerk time law rests), hands passing
through the EE's nominal position, hands resting 5-12 cm off the path, and fast random
reaching with several seeds. Timings are set from the nominal schedule of the default task
(four 5 s minimum-jerk passes, forward then back): the robot is nominally at path parameter s
of a forward pass at 5 x where 10x^3 - 15x^4 + 6x^5 = s.

    python3 sim_robot/scripts/make_hard_scenarios.py sim_robot/scenarios
"""
import math
import sys
from pathlib import Path

TASK = """[task]
control_points = [
    [0.40, -0.30, 0.30],
    [0.50, -0.25, 0.30],
    [0.55, -0.12, 0.30],
    [0.55, 0.00, 0.30],
    [0.55, 0.12, 0.30],
    [0.50, 0.25, 0.30],
    [0.40, 0.30, 0.30],
]
pass_time_s = 5.0
passes = 4
time_law = "min-jerk"
"""


def min_jerk_inverse(s):
    lo, hi = 0.0, 1.0
    for _ in range(60):
        x = (lo + hi) / 2
        if 10 * x**3 - 15 * x**4 + 6 * x**5 < s:
            lo = x
        else:
            hi = x
    return (lo + hi) / 2


def at_time(s, pass_index):
    """Nominal time at which the robot is at path parameter s in pass `pass_index` (0-based)."""
    x = min_jerk_inverse(s if pass_index % 2 == 0 else 1.0 - s)
    return 5.0 * pass_index + 5.0 * x


def peak(frm, to, t):
    d = sum((a - b) ** 2 for a, b in zip(frm, to)) ** 0.5
    return 1.875 * d / t


def reach(name, desc, seed, at_s, frm, to, start, move, hold, leave=0.8, tremor=None, camera=None):
    lines = [
        f'name = "{name}"',
        f'description = "{desc} Peak {peak(frm, to, move):.2f} m/s."',
        f"seed = {seed}",
        "max_duration_s = 60.0",
        "completion_budget_s = 15.0",
        "",
        TASK,
        "[hand]",
        'motion = "reach"',
        f"at_s = {at_s}",
        f"from_m = [{frm[0]}, {frm[1]}, {frm[2]}]",
        f"to_m = [{to[0]}, {to[1]}, {to[2]}]",
        f"start_s = {start:.3f}",
        f"move_time_s = {move}",
        f"hold_s = {hold}",
        f"leave_s = {leave}",
    ]
    if tremor:
        lines += ["", "[hand_tremor]", f"amplitude_m = {tremor}", f"seed = {seed}"]
    if camera:
        lines += ["", "[sim_camera]"] + camera
    return "\n".join(lines) + "\n"


def through(name, desc, seed, at_s, frm, to, pass_index, speed):
    """A straight-through reach timed so the hand crosses the anchor when the robot is due."""
    d = sum((a - b) ** 2 for a, b in zip(frm, to)) ** 0.5
    move = math.ceil(1.875 * d / speed * 1000) / 1000
    start = at_time(at_s, pass_index) - move / 2
    # The way back (to `frm`) at an unhurried 1.2 m/s peak.
    return reach(name, desc, seed, at_s, frm, to, start, move, 0.3, leave=round(max(0.8, 1.875 * d / 1.2), 2))


def random(name, desc, seed, hand_seed, box_min, box_max, segment, start, duration):
    return "\n".join(
        [
            f'name = "{name}"',
            f'description = "{desc}"',
            f"seed = {seed}",
            "max_duration_s = 80.0",
            "completion_budget_s = 15.0",
            "",
            TASK,
            "[hand]",
            'motion = "random-reaching"',
            f"seed = {hand_seed}",
            f"box_min = [{box_min[0]}, {box_min[1]}, {box_min[2]}]",
            f"box_max = [{box_max[0]}, {box_max[1]}, {box_max[2]}]",
            f"segment_s = [{segment[0]}, {segment[1]}]",
            f"start_s = {start}",
            f"duration_s = {duration}",
        ]
    ) + "\n"


def scenarios():
    # Reaches onto the path where the robot is due, arriving 3 cm above it.
    yield "15_reach_side_fast_forward", reach(
        "reach-side-fast-forward",
        "A fast reach from the operator's side onto the path where the robot is due (forward pass).",
        15, 0.4, [0.0, 0.45, 0.0], [0.0, 0.0, 0.03], at_time(0.4, 0) - 0.5, 0.45, 1.0)
    yield "16_reach_side_fast_backward", reach(
        "reach-side-fast-backward",
        "A fast reach along the path, from where the robot is heading, onto where it is due (backward pass).",
        16, 0.6, [0.45, 0.0, 0.05], [0.0, 0.0, 0.03], at_time(0.6, 1) - 0.6, 0.56, 1.0)
    yield "17_reach_above_forward", reach(
        "reach-above-forward",
        "A reach straight down from 45 cm above the path onto it (forward pass).",
        17, 0.3, [0.0, 0.0, 0.45], [0.0, 0.0, 0.02], at_time(0.3, 2) - 0.65, 0.6, 1.0, tremor=0.006)
    yield "18_reach_low_backward", reach(
        "reach-low-backward",
        "A fast reach from below and ahead onto the path (backward pass).",
        18, 0.75, [-0.1, 0.4, -0.05], [0.0, 0.0, 0.0], at_time(0.75, 3) - 0.45, 0.4, 0.8)
    # Darts onto a still robot: the passes start and end at rest.
    yield "19_dart_still_end", reach(
        "dart-still-end",
        "A dart onto the robot while it rests at the end of the first pass.",
        19, 1.0, [-0.1, 0.4, 0.1], [0.0, 0.0, 0.03], 4.7, 0.4, 1.0)
    yield "20_dart_still_start", reach(
        "dart-still-start",
        "A dart onto the robot before it has left the start of the task.",
        20, 0.0, [0.2, 0.35, 0.15], [0.0, 0.0, 0.02], 0.0, 0.42, 0.8)
    # Hands passing through the EE's nominal position.
    yield "21_through_ee_forward", through(
        "through-ee-forward",
        "The hand passes straight through where the robot is due, 5 cm above the path (forward pass).",
        21, 0.5, [0.0, 0.5, 0.05], [0.0, -0.3, 0.05], 2, 1.5)
    yield "22_through_ee_backward_fast", through(
        "through-ee-backward-fast",
        "The hand passes straight through where the robot is due at 2 m/s (backward pass).",
        22, 0.35, [0.1, 0.5, 0.0], [-0.1, -0.3, 0.0], 1, 2.0)
    yield "23_through_ee_diagonal", through(
        "through-ee-diagonal",
        "A diagonal pass from above through where the robot is due at 1.2 m/s (forward pass).",
        23, 0.65, [0.12, 0.3, 0.2], [-0.12, -0.3, -0.06], 0, 1.2)
    # Hands resting 5-12 cm off the path at several points.
    yield "24_rest_5cm_side", reach(
        "rest-5cm-side",
        "The hand comes to rest 5 cm beside the path for 4 s.",
        24, 0.3, [0.0, 0.5, 0.05], [0.0, 0.05, 0.0], 1.0, 1.0, 4.0, tremor=0.005)
    yield "25_rest_12cm_above_late", reach(
        "rest-12cm-above-late",
        "The hand rests 12 cm above the path in the second and third passes.",
        25, 0.7, [0.0, 0.4, 0.25], [0.0, 0.0, 0.12], 6.0, 1.0, 5.0, tremor=0.006)
    yield "26_rest_7cm_below", reach(
        "rest-7cm-below",
        "The hand rests 7 cm below the path for 4 s.",
        26, 0.45, [0.0, 0.45, -0.05], [0.0, 0.0, -0.07], 9.0, 1.0, 4.0, tremor=0.005)
    yield "27_rest_9cm_front_side", reach(
        "rest-9cm-front-side",
        "The hand comes down from above to rest 9 cm beside the path on the robot's side, slightly above it, for 5 s.",
        27, 0.6, [0.0, -0.09, 0.45], [0.0, -0.09, 0.02], 3.0, 1.0, 5.0, tremor=0.005)
    # Fast random reaching close to the path.
    yield "28_random_fast_1", random(
        "random-fast-1", "Fast random reaching close to the path (seed 31).",
        28, 31, [0.35, -0.30, 0.24], [0.60, 0.30, 0.42], [0.65, 1.0], 1.0, 12.0)
    yield "29_random_fast_2", random(
        "random-fast-2", "Fast random reaching close to the path (seed 42).",
        29, 42, [0.35, -0.30, 0.24], [0.60, 0.30, 0.42], [0.65, 1.0], 2.0, 12.0)


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "sim_robot/scenarios")
    for stem, text in scenarios():
        (out / f"{stem}.toml").write_text(text)


if __name__ == "__main__":
    main()
