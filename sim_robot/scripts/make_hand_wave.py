#!/usr/bin/env python3
"""Write scenarios/data/hand_wave.csv: a synthetic "recording" of a hand for the replay
scenario (we have no real recording to ship). In hand-local coordinates (metres, seconds): the
hand comes in from 40 cm away (+x) to 8 cm above the origin in 1 s (minimum jerk), waves
±6 cm along y at 1.2 Hz for 3 s, and goes back out in 1 s. Sampled at 100 Hz.

    python3 sim_robot/scripts/make_hand_wave.py > sim_robot/scenarios/data/hand_wave.csv
"""
import math


def ease(x):
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10 - 15 * x + 6 * x * x)


print("t,x,y,z")
for k in range(501):
    t = k / 100.0
    if t < 1.0:
        s = ease(t)
        x, y, z = 0.4 * (1 - s), 0.0, 0.08 + 0.1 * (1 - s)
    elif t < 4.0:
        w = min(t - 1.0, 4.0 - t, 0.25) / 0.25  # fade the wave in and out
        x, y, z = 0.0, 0.06 * w * math.sin(2 * math.pi * 1.2 * (t - 1.0)), 0.08
    else:
        s = ease(t - 4.0)
        x, y, z = 0.4 * s, 0.0, 0.08 + 0.1 * s
    print(f"{t:.2f},{x:.5f},{y:.5f},{z:.5f}")
