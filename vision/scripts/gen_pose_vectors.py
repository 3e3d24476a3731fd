#!/usr/bin/env python3
"""Reference vectors for the planar pose solver, from OpenCV.

For random square-tag poses (0.3-2 m, tilts up to 75 deg, some with lens distortion), project
the four corners with cv2.projectPoints, add pixel noise (0, 0.3 or 1 px), and solve with
cv2.solvePnP(SOLVEPNP_IPPE_SQUARE) followed by cv2.solvePnPRefineLM (the reprojection-error
minimum our solver also converges to).

Usage: python3 vision/scripts/gen_pose_vectors.py > vision/tests/data/opencv_pose.json
Generated with opencv-python-headless 5.1.0.95, numpy 2.4.6.
"""
import json

import cv2
import numpy as np

rng = np.random.default_rng(20261214)
SIZE = 0.08
h = SIZE / 2
# AprilTag corner order in the tag frame (x right, y down): bl, br, tr, tl.
OBJ = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
K = np.array([[615.0, 0, 319.5], [0, 615.0, 239.5], [0, 0, 1]])
cases = []
while len(cases) < 60:
    d = rng.uniform(0.3, 2.0)
    tilt = np.radians(rng.uniform(0, 75))
    axis = rng.uniform(0, 2 * np.pi)
    roll = rng.uniform(-np.pi, np.pi)
    # Tag facing the camera, tilted about an in-plane axis, turned about its normal.
    rvec_tilt = np.array([np.cos(axis), np.sin(axis), 0.0]) * tilt
    R = cv2.Rodrigues(rvec_tilt)[0] @ cv2.Rodrigues(np.array([0, 0, roll]))[0]
    t = np.array([rng.uniform(-0.3, 0.3) * d, rng.uniform(-0.2, 0.2) * d, d])
    dist = np.zeros(5)
    if len(cases) % 4 == 3:
        dist = np.array([-0.12, 0.06, 0.001, -0.0015, -0.01])
    rvec = cv2.Rodrigues(R)[0]
    img, _ = cv2.projectPoints(OBJ, rvec, t, K, dist)
    img = img.reshape(4, 2)
    noise = [0.0, 0.3, 1.0][len(cases) % 3]
    img = img + rng.normal(0, noise, img.shape) if noise > 0 else img
    if not ((img[:, 0] > 0).all() and (img[:, 0] < 639).all()
            and (img[:, 1] > 0).all() and (img[:, 1] < 479).all()):
        continue
    ok, rv, tv = cv2.solvePnP(OBJ, img, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    assert ok
    rv, tv = cv2.solvePnPRefineLM(OBJ, img, K, dist, rv, tv)
    proj, _ = cv2.projectPoints(OBJ, rv, tv, K, dist)
    rms = float(np.sqrt(((proj.reshape(4, 2) - img) ** 2).sum(axis=1).mean()))
    cases.append({
        "noise_px": noise,
        "distortion": dist.tolist(),
        "corners_px": img.tolist(),
        "true_translation": t.tolist(),
        "true_rvec": rvec.ravel().tolist(),
        "opencv_translation": tv.ravel().tolist(),
        "opencv_rvec": rv.ravel().tolist(),
        "opencv_rms_px": rms,
    })
json.dump({"tag_size_m": SIZE, "fx": 615.0, "fy": 615.0, "cx": 319.5, "cy": 239.5,
           "width": 640, "height": 480, "cases": cases}, __import__("sys").stdout, indent=1)
