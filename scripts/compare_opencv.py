"""OpenCV's SIFT + findEssentialMat + recoverPose beside ours, on the same test pairs of a
scene with the same K, one thread each: medians and time per pair. Run by hand:

    pip install opencv-contrib-python-headless==4.14.0.94
    cargo build --release
    python3 scripts/compare_opencv.py rpnet-data/synthetic [small|full]
"""
import json
import os
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

BIN = os.path.join(os.path.dirname(__file__), "..", "target", "release", "rpnet-gpu")
scene = sys.argv[1] if len(sys.argv) > 1 else "rpnet-data/synthetic"
mode = sys.argv[2] if len(sys.argv) > 2 else "full"
cv2.setNumThreads(1)


def quat_to_mat(w, x, y, z):
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def focals(path):
    lines = [l for l in open(path).read().splitlines()]
    n = int(next(l for l in lines[1:] if l.strip()))
    start = lines.index(str(n)) + 1 if str(n) in lines else 3
    out = {}
    for l in lines[start:start + n]:
        f = l.split()
        out[f[0].replace(".jpg", ".png")] = float(f[1])
    return out


def scenario(img, focal):
    """The image and K of a scenario, as src/baseline/mod.rs builds them."""
    h, w = img.shape[:2]
    if mode == "full":
        return img, focal, w / 2.0, h / 2.0
    s = 256.0 / min(w, h)
    if s != 1.0:
        img = cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
    rh, rw = img.shape[:2]
    x0, y0 = (rw - 224) // 2, (rh - 224) // 2
    return img[y0:y0 + 224, x0:x0 + 224], focal * s, (w / 2 + 0.5) * s - 0.5 - x0, (h / 2 + 0.5) * s - 0.5 - y0


with tempfile.TemporaryDirectory() as tmp:
    subprocess.run([BIN, "pairs", "--scene", scene, "--out", tmp], check=True, capture_output=True)
    rows = [l.split() for l in open(os.path.join(tmp, "pairs_test.txt")).read().splitlines()[3:] if l.strip()]
fs = focals(os.path.join(scene, "reconstruction.nvm"))
sift = cv2.SIFT_create()
t_err, r_err, d_err, fails = [], [], [], 0
started = time.time()
for r in rows:
    a, b = r[0], r[8]
    ca, qa = np.array(list(map(float, r[1:4]))), quat_to_mat(*map(float, r[4:8]))
    cb, qb = np.array(list(map(float, r[9:12]))), quat_to_mat(*map(float, r[12:16]))
    R_true, T_true = qb @ qa.T, qb @ (ca - cb)
    ia, fa, cxa, cya = scenario(cv2.imread(os.path.join(scene, a), cv2.IMREAD_GRAYSCALE), fs[a])
    ib, fb, cxb, cyb = scenario(cv2.imread(os.path.join(scene, b), cv2.IMREAD_GRAYSCALE), fs[b])
    ka, da = sift.detectAndCompute(ia, None)
    kb, db = sift.detectAndCompute(ib, None)
    ok = da is not None and db is not None
    if ok:
        m = sorted(cv2.BFMatcher(cv2.NORM_L2, crossCheck=True).match(da, db), key=lambda x: x.distance)[:100]
        ok = len(m) >= 5
    if ok:
        p1 = np.array([[(ka[x.queryIdx].pt[0] - cxa) / fa, (ka[x.queryIdx].pt[1] - cya) / fa] for x in m])
        p2 = np.array([[(kb[x.trainIdx].pt[0] - cxb) / fb, (kb[x.trainIdx].pt[1] - cyb) / fb] for x in m])
        E, mask = cv2.findEssentialMat(p1, p2, np.eye(3), cv2.RANSAC, 0.999, 1e-3)
        ok = E is not None and E.shape[0] >= 3
    if ok:
        n, R, t, _ = cv2.recoverPose(E[:3], p1, p2, np.eye(3), mask=mask)
        ok = n > 0
    L = np.linalg.norm(T_true)
    if not ok:
        fails += 1
        t_err.append(2 * L), r_err.append(180.0), d_err.append(180.0)
        continue
    t = t.ravel() / np.linalg.norm(t)
    t_err.append(np.linalg.norm(t * L - T_true))
    r_err.append(np.degrees(np.arccos(np.clip((np.trace(R.T @ R_true) - 1) / 2, -1, 1))))
    d_err.append(np.degrees(np.arccos(np.clip(t @ T_true / L, -1, 1))))
cv_time = (time.time() - started) / len(rows)
ours = json.loads(subprocess.run([BIN, "baseline", "--scene", scene, "--features", "sift", "--mode", mode, "--workers", "1", "--json", "--out", tempfile.gettempdir()],
                                 check=True, capture_output=True, text=True).stdout)
s = ours["summary"]
print(f"{len(rows)} test pairs of {scene}, mode {mode}, one thread each")
print(f"{'':<22}{'T (m)':>8}{'R (deg)':>10}{'dir (deg)':>11}{'failures':>10}{'s/pair':>9}")
print(f"{'OpenCV ' + cv2.__version__:<22}{np.median(t_err):>8.2f}{np.median(r_err):>10.2f}{np.median(d_err):>11.1f}{fails:>10}{cv_time:>9.3f}")
print(f"{'rpnet-gpu':<22}{s['median_translation_m']:>8.2f}{s['median_rotation_deg']:>10.2f}{s['median_direction_deg']:>11.1f}{s['failures']:>10}{ours['seconds_per_pair']:>9.3f}")
