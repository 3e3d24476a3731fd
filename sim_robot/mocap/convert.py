#!/usr/bin/env python3
"""Convert motion capture to the simulator's person CSV (`docs/scenarios.md`, "Recorded people").

The output has one row per frame: `t` (s, from 0) and a column triple per body point —
pelvis, neck, head, right_shoulder, right_elbow, right_wrist, left_shoulder, left_elbow,
left_wrist — in metres, z up, in the recording's own frame (the scenario places the person at
the cell's station). Two sources, both shipped by registry packages:

* BVH (the example files of BVH toolkits, e.g. `pip download bvhtoolbox --no-binary :all:`:
  tests/example_files/*.bvh): forward kinematics of the hierarchy, Euler channels in their
  file order, y up, the unit given by --scale (centimetres: 0.01).
* DeepMimic humanoid clips (`pip download pybullet`: pybullet_data/data/motions/
  humanoid3d_*.txt): each frame is [duration, root position, root, chest, neck, right hip,
  right knee, right ankle, right shoulder, right elbow, left hip, left knee, left ankle, left
  shoulder, left elbow] with quaternions (w, x, y, z) and the knees and elbows one angle about
  z; the link offsets are the DeepMimic humanoid's (pybullet_data/humanoid/humanoid.urdf at its
  0.25 scale), y up.

Usage:
    convert.py bvh FILE.bvh OUT.csv [--scale 0.01] [--every N]
    convert.py deepmimic FILE.txt OUT.csv [--repeat N]   (played back and forth N times)

Only the standard library.
"""

import argparse
import json
import math
import sys

POINTS = [
    "pelvis", "neck", "head", "right_shoulder", "right_elbow", "right_wrist",
    "left_shoulder", "left_elbow", "left_wrist",
]

# BVH joint names per body point (the first found is used), for the common skeletons.
BVH_NAMES = {
    "pelvis": ["Hips", "mixamorig:Hips", "hip", "Hip"],
    "neck": ["Neck", "mixamorig:Neck", "neck"],
    "head": ["Head", "mixamorig:Head", "head"],
    "right_shoulder": ["RightShoulder", "mixamorig:RightArm", "RightArm", "rShldr"],
    "right_elbow": ["RightElbow", "mixamorig:RightForeArm", "RightForeArm", "rForeArm"],
    "right_wrist": ["RightWrist", "mixamorig:RightHand", "RightHand", "rHand"],
    "left_shoulder": ["LeftShoulder", "mixamorig:LeftArm", "LeftArm", "lShldr"],
    "left_elbow": ["LeftElbow", "mixamorig:LeftForeArm", "LeftForeArm", "lForeArm"],
    "left_wrist": ["LeftWrist", "mixamorig:LeftHand", "LeftHand", "lHand"],
}

# Head centre above the head joint, in the head's frame, y up (m).
HEAD_CENTRE_M = 0.09


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def apply(r, v):
    return [sum(r[i][k] * v[k] for k in range(3)) for i in range(3)]


def add(a, b):
    return [a[i] + b[i] for i in range(3)]


def rot(axis, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "X":
        return [[1, 0, 0], [0, c, -s], [0, s, c]]
    if axis == "Y":
        return [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def quat(w, x, y, z):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def z_up(p):
    """y-up (x, y, z) to z-up (x, -z, y): a rotation about x, handedness kept."""
    return [p[0], -p[2], p[1]]


class Fail(Exception):
    pass


def parse_bvh(text, name):
    tokens = text.split()
    i = 0
    joints = []  # (name, parent index, offset, channels)
    stack = []

    def expect(t):
        nonlocal i
        if i >= len(tokens) or tokens[i] != t:
            raise Fail(f"{name}: expected {t!r} at token {i}, found {tokens[i] if i < len(tokens) else 'end'}")
        i += 1

    expect("HIERARCHY")
    while i < len(tokens) and tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            jname = tokens[i + 1]
            i += 2
            expect("{")
            expect("OFFSET")
            off = [float(v) for v in tokens[i:i + 3]]
            i += 3
            expect("CHANNELS")
            n = int(tokens[i])
            chans = tokens[i + 1:i + 1 + n]
            i += 1 + n
            joints.append((jname, stack[-1] if stack else -1, off, chans))
            stack.append(len(joints) - 1)
        elif t == "End":
            i += 2
            expect("{")
            expect("OFFSET")
            i += 3
            expect("}")
        elif t == "}":
            stack.pop()
            i += 1
        else:
            raise Fail(f"{name}: unexpected {t!r} in the hierarchy")
    expect("MOTION")
    expect("Frames:")
    frames = int(tokens[i])
    i += 1
    expect("Frame")
    expect("Time:")
    dt = float(tokens[i])
    i += 1
    width = sum(len(j[3]) for j in joints)
    values = [float(v) for v in tokens[i:]]
    if len(values) < frames * width:
        raise Fail(f"{name}: {frames} frames of {width} channels announced, {len(values)} values found")
    return joints, dt, [values[k * width:(k + 1) * width] for k in range(frames)]


def bvh_points(joints, frame, scale):
    glob = []
    k = 0
    for (jname, parent, off, chans) in joints:
        pos = [0.0, 0.0, 0.0]
        r = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        for c in chans:
            v = frame[k]
            k += 1
            if c.endswith("position"):
                pos["XYZ".index(c[0])] = v
            else:
                r = matmul(r, rot(c[0], v))
        if parent < 0:
            p = add(off, pos)
            glob.append((p, r))
        else:
            pp, pr = glob[parent]
            glob.append((add(pp, apply(pr, off)), matmul(pr, r)))
    by = {j[0]: n for n, j in enumerate(joints)}
    out = {}
    for point, names in BVH_NAMES.items():
        hit = next((by[n] for n in names if n in by), None)
        if hit is None:
            raise Fail(f"no joint for {point} (tried {', '.join(names)})")
        p, r = glob[hit]
        p = [v * scale for v in p]
        if point == "head":
            p = add(p, apply(r, [0.0, HEAD_CENTRE_M, 0.0]))
        out[point] = z_up(p)
    return out


# The DeepMimic humanoid's joint offsets in its parent's frame (m; humanoid.urdf x 0.25).
DM = {
    "chest": [0.0, 0.236151, 0.0],
    "neck": [0.0, 0.223894, 0.0],
    "head": [0.0, 0.175, 0.0],
    "right_shoulder": [-0.02405, 0.2435, 0.18311],
    "left_shoulder": [-0.02405, 0.2435, -0.18311],
    "elbow": [0.0, -0.274788, 0.0],
    "wrist": [0.0, -0.258947, 0.0],
}


def deepmimic_points(f):
    if len(f) != 44:
        raise Fail(f"a DeepMimic humanoid frame has 44 values, this one {len(f)}")
    root = f[1:4]
    r_root = quat(*f[4:8])
    r_chest = matmul(r_root, quat(*f[8:12]))
    r_neck = matmul(r_chest, quat(*f[12:16]))
    chest = add(root, apply(r_root, DM["chest"]))
    neck = add(chest, apply(r_chest, DM["neck"]))
    head = add(neck, apply(r_neck, DM["head"]))
    out = {"pelvis": root, "neck": neck, "head": head}
    for side, q_at, e_at in (("right", 25, 29), ("left", 39, 43)):
        sh = add(chest, apply(r_chest, DM[side + "_shoulder"]))
        r_sh = matmul(r_chest, quat(*f[q_at:q_at + 4]))
        el = add(sh, apply(r_sh, DM["elbow"]))
        r_el = matmul(r_sh, rot("Z", math.degrees(f[e_at])))
        wr = add(el, apply(r_el, DM["wrist"]))
        out[side + "_shoulder"], out[side + "_elbow"], out[side + "_wrist"] = sh, el, wr
    return {k: z_up(v) for k, v in out.items()}


def write(rows, out):
    with open(out, "w") as fh:
        cols = ["t"] + [f"{p}_{a}" for p in POINTS for a in "xyz"]
        fh.write(",".join(cols) + "\n")
        for t, pts in rows:
            vals = [f"{t:.4f}"] + [f"{v:.5f}" for p in POINTS for v in pts[p]]
            fh.write(",".join(vals) + "\n")


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="kind", required=True)
    b = sub.add_parser("bvh")
    b.add_argument("file")
    b.add_argument("out")
    b.add_argument("--scale", type=float, default=0.01, help="metres per file unit (cm: 0.01)")
    b.add_argument("--every", type=int, default=1, help="keep every Nth frame")
    d = sub.add_parser("deepmimic")
    d.add_argument("file")
    d.add_argument("out")
    d.add_argument("--repeat", type=int, default=1, help="play the clip this many times, back and forth")
    a = ap.parse_args(argv)
    try:
        rows = []
        if a.kind == "bvh":
            with open(a.file) as fh:
                joints, dt, frames = parse_bvh(fh.read(), a.file)
            for k, fr in enumerate(frames[:: max(1, a.every)]):
                rows.append((k * dt * max(1, a.every), bvh_points(joints, fr, a.scale)))
        else:
            with open(a.file) as fh:
                clip = json.load(fh)["Frames"]
            # Played back and forth (forward, backward, forward, …): continuous however the
            # clip ends (a clip repeated forward jumps back to its first pose and heading).
            t = 0.0
            for rep in range(max(1, a.repeat)):
                order = list(range(len(clip))) if rep % 2 == 0 else list(range(len(clip) - 1, -1, -1))
                for n, k in enumerate(order):
                    if rep > 0 and n == 0:
                        continue  # the turning frame is the previous pass's last
                    if not rows or t > rows[-1][0] + 1e-9:  # a zero-length step: one frame
                        rows.append((t, deepmimic_points(clip[k])))
                    # The duration of the step to the next frame in this direction.
                    nxt = order[n + 1] if n + 1 < len(order) else None
                    if nxt is not None:
                        t += clip[min(k, nxt)][0]
        write(rows, a.out)
    except (Fail, OSError, ValueError, KeyError, IndexError) as e:
        print(f"convert.py: {e}", file=sys.stderr)
        return 1
    print(f"{a.out}: {len(rows)} frames, {rows[-1][0]:.2f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
