"""Writes tests/fixtures/baseline/: what OpenCV's pinned wheel computes on a few synthetic
cases, for the Rust tests to compare against. Run by hand (not by the tests):

    pip install opencv-contrib-python-headless==4.14.0.94
    python3 scripts/make_baseline_fixtures.py

- correspondences_N.json: pixel points of a random relative pose with pixel noise and
  outliers, K, and OpenCV's findEssentialMat (RANSAC, prob 0.999, threshold 1 px) E and
  inlier mask, recoverPose's R, t and its mask, plus the true R and t.
- card_N.png and card_N_warped.png, sift_N.json: a textured test card and a rotated,
  scaled copy, with OpenCV's SIFT keypoints on both and its cross-checked matches.
"""
import json
import os

import cv2
import numpy as np

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "baseline")
os.makedirs(OUT, exist_ok=True)
rng = np.random.default_rng(11)
print("OpenCV", cv2.__version__)


def rotation(axis, deg):
    axis = axis / np.linalg.norm(axis)
    r, _ = cv2.Rodrigues(axis * np.radians(deg))
    return r


for case in range(4):
    focal, cx, cy = 400.0 + 100 * case, 320.0, 240.0
    K = np.array([[focal, 0, cx], [0, focal, cy], [0, 0, 1.0]])
    R = rotation(rng.normal(size=3), rng.uniform(5, 25))
    t = rng.normal(size=3)
    t /= np.linalg.norm(t)
    pts1, pts2 = [], []
    while len(pts1) < 150:
        p = np.array([rng.uniform(-3, 3), rng.uniform(-2, 2), rng.uniform(4, 12)])
        q = R @ p + t
        if q[2] < 1:
            continue
        a = K @ (p / p[2])
        b = K @ (q / q[2])
        if not (0 <= a[0] < 640 and 0 <= a[1] < 480 and 0 <= b[0] < 640 and 0 <= b[1] < 480):
            continue
        pts1.append(a[:2] + rng.normal(scale=0.3, size=2))
        pts2.append(b[:2] + rng.normal(scale=0.3, size=2))
    pts1, pts2 = np.array(pts1), np.array(pts2)
    outliers = rng.choice(150, size=45 + 15 * case, replace=False)
    pts2[outliers] = rng.uniform([0, 0], [640, 480], size=(len(outliers), 2))
    E, mask = cv2.findEssentialMat(pts1, pts2, K, cv2.RANSAC, 0.999, 1.0)
    E = E[:3]
    n, Rr, tr, pose_mask = cv2.recoverPose(E, pts1, pts2, K, mask=mask.copy())
    json.dump(
        {
            "opencv": cv2.__version__,
            "K": K.tolist(),
            "pts1": pts1.tolist(),
            "pts2": pts2.tolist(),
            "outliers": sorted(int(i) for i in outliers),
            "true_R": R.tolist(),
            "true_t": t.tolist(),
            "E": E.tolist(),
            "inliers": mask.ravel().astype(int).tolist(),
            "R": Rr.tolist(),
            "t": tr.ravel().tolist(),
            "pose_inliers": int(n),
        },
        open(os.path.join(OUT, f"correspondences_{case}.json"), "w"),
        indent=1,
    )


def card(w, h, seed):
    """Elongated blobs at random orientations (as the Rust tests' card)."""
    r = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    v = np.zeros((h, w))
    for _ in range(160):
        bx, by, rad, th, a = r.uniform(0, w), r.uniform(0, h), r.uniform(2, 8), r.uniform(0, np.pi), r.uniform(-1, 1)
        dx, dy = xx - bx, yy - by
        u, vv = dx * np.cos(th) + dy * np.sin(th), -dx * np.sin(th) + dy * np.cos(th)
        v += a * np.exp(-(u * u / (9 * rad * rad) + vv * vv / (rad * rad)) / 2)
    return np.clip(128 + 90 * v, 0, 255).astype(np.uint8)


sift = cv2.SIFT_create()
for case, (deg, scale) in enumerate([(25.0, 1.0), (0.0, 1.25)]):
    img = card(240, 240, 20 + case)
    M = cv2.getRotationMatrix2D((120, 120), -deg, scale)  # OpenCV's angle is counter-clockwise on screen
    warped = cv2.warpAffine(img, M, (240, 240), flags=cv2.INTER_LINEAR, borderValue=128)
    cv2.imwrite(os.path.join(OUT, f"card_{case}.png"), img)
    cv2.imwrite(os.path.join(OUT, f"card_{case}_warped.png"), warped)
    ka, da = sift.detectAndCompute(img, None)
    kb, db = sift.detectAndCompute(warped, None)
    matches = cv2.BFMatcher(cv2.NORM_L2, crossCheck=True).match(da, db)
    kp = lambda ks: [[k.pt[0], k.pt[1], k.size, k.angle] for k in ks]
    json.dump(
        {
            "opencv": cv2.__version__,
            "warp": M.tolist(),
            "keypoints": kp(ka),
            "keypoints_warped": kp(kb),
            "matches": [[m.queryIdx, m.trainIdx, m.distance] for m in matches],
        },
        open(os.path.join(OUT, f"sift_{case}.json"), "w"),
    )
print("wrote", sorted(os.listdir(OUT)))
