"""OpenCV's keypoint pipeline beside ours on the same test pairs of a scene, the same K, one
thread each, features computed once per frame in both: medians, failures, the share of
cross-checked matches consistent with the true geometry, and CPU time per pair (features
included, shared by the pairs a frame is in). With the scene's pair_kinds.txt (synthetic
scenes), the medians are also split by pair kind. Run by hand:

    pip install opencv-contrib-python-headless==4.14.0.94 numpy
    cargo build --release
    python3 scripts/compare_opencv.py SCENE [small|full] [--features sift|surf|both] [--json OUT]

OpenCV's SURF lives in the non-free contrib module, which the PyPI wheels do not build; so
OpenCV runs SIFT, and ours runs SIFT and (with --features both or surf) SURF as well.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

BIN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "target", "release", "rpnet-gpu")
THRESHOLD = 1e-3  # RANSAC threshold on normalised coordinates (the authors')
KEEP = 100  # the best cross-checked matches kept (the authors')


def quat_to_mat(w, x, y, z):
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def focals(path):
    lines = open(path).read().splitlines()
    i = 1
    while not lines[i].strip():
        i += 1
    n = int(lines[i])
    out = {}
    for l in lines[i + 1:i + 1 + n]:
        f = l.split()
        out[f[0].replace(".jpg", ".png")] = float(f[1])
    return out


def scenario(img, focal, mode):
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


def skew(t):
    return np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])


def sampson(E, p1, p2):
    """Squared Sampson errors of normalised correspondences (N x 2 each) under E."""
    x1 = np.hstack([p1, np.ones((len(p1), 1))])
    x2 = np.hstack([p2, np.ones((len(p2), 1))])
    Ex1 = x1 @ E.T
    Etx2 = x2 @ E
    num = np.sum(x2 * Ex1, axis=1) ** 2
    den = Ex1[:, 0] ** 2 + Ex1[:, 1] ** 2 + Etx2[:, 0] ** 2 + Etx2[:, 1] ** 2
    return num / np.maximum(den, 1e-300)


def pair_kinds(scene):
    path = os.path.join(scene, "pair_kinds.txt")
    if not os.path.exists(path):
        return None
    out = {}
    for l in open(path):
        if l.startswith("#") or not l.strip():
            continue
        f = l.split()
        out[(f[0], f[1])] = f[2]
    return out


def median(v):
    return float(np.median(v)) if len(v) else float("nan")


def summarise(rows):
    return {
        "pairs": len(rows),
        "failures": sum(r["failed"] for r in rows),
        "t": median([r["t"] for r in rows]),
        "r": median([r["r"] for r in rows]),
        "d": median([r["d"] for r in rows]),
    }


def run_opencv(scene, mode, pairs):
    fs = focals(os.path.join(scene, "reconstruction.nvm"))
    sift = cv2.SIFT_create()
    frames = sorted({p[0] for p in pairs} | {p[8] for p in pairs})
    feats = {}
    started = time.process_time()
    for name in frames:
        img, f, cx, cy = scenario(cv2.imread(os.path.join(scene, name), cv2.IMREAD_GRAYSCALE), fs[name], mode)
        k, d = sift.detectAndCompute(img, None)
        feats[name] = (np.array([p.pt for p in k]).reshape(-1, 2), d, f, cx, cy)
    feature_time = time.process_time() - started
    matcher = cv2.BFMatcher(cv2.NORM_L2, crossCheck=True)
    rows = []
    started = time.process_time()
    for r in pairs:
        a, b = r[0], r[8]
        ca, Ra = np.array(list(map(float, r[1:4]))), quat_to_mat(*map(float, r[4:8]))
        cb, Rb = np.array(list(map(float, r[9:12]))), quat_to_mat(*map(float, r[12:16]))
        R_true, T_true = Rb @ Ra.T, Rb @ (ca - cb)
        L = np.linalg.norm(T_true)
        E_true = skew(T_true / L) @ R_true
        ka, da, fa, cxa, cya = feats[a]
        kb, db, fb, cxb, cyb = feats[b]
        ok = da is not None and db is not None and len(da) > 0 and len(db) > 0
        correct_all = correct_kept = float("nan")
        if ok:
            m = sorted(matcher.match(da, db), key=lambda x: x.distance)
            if m:
                qa, qb = np.array([x.queryIdx for x in m]), np.array([x.trainIdx for x in m])
                p1_all = (ka[qa] - [cxa, cya]) / fa
                p2_all = (kb[qb] - [cxb, cyb]) / fb
                good = sampson(E_true, p1_all, p2_all) < THRESHOLD ** 2
                correct_all, correct_kept = float(good.mean()), float(good[:KEEP].mean())
            m = m[:KEEP]
            ok = len(m) >= 5
        if ok:
            p1, p2 = p1_all[:KEEP], p2_all[:KEEP]
            E, mask = cv2.findEssentialMat(p1, p2, np.eye(3), cv2.RANSAC, 0.999, THRESHOLD)
            ok = E is not None and E.shape[0] >= 3
        if ok:
            n, R, t, _ = cv2.recoverPose(E[:3], p1, p2, np.eye(3), mask=mask)
            ok = n > 0
        row = {"a": a, "b": b, "correct_all": correct_all, "correct_kept": correct_kept}
        if not ok:
            row.update(failed=True, t=2 * L, r=180.0, d=180.0)
        else:
            t = t.ravel() / np.linalg.norm(t)
            row.update(failed=False, t=float(np.linalg.norm(t * L - T_true)),
                       r=float(np.degrees(np.arccos(np.clip((np.trace(R.T @ R_true) - 1) / 2, -1, 1)))),
                       d=float(np.degrees(np.arccos(np.clip(t @ T_true / L, -1, 1)))))
        rows.append(row)
    pair_time = time.process_time() - started
    return rows, feature_time, pair_time


def run_ours(scene, mode, features, out):
    started = time.time()
    res = subprocess.run([BIN, "baseline", "--scene", scene, "--features", features, "--mode", mode, "--workers", "1", "--json", "--out", out],
                         check=True, capture_output=True, text=True)
    wall = time.time() - started
    summary = json.loads(res.stdout)
    results = json.load(open(summary["results"]))
    rows = []
    for p in results["pairs"]:
        e = p["errors"]
        rows.append({"a": p["image_a"], "b": p["image_b"], "failed": e["failed"], "t": e["translation_m"], "r": e["rotation_deg"], "d": e["direction_deg"],
                     "correct_all": p.get("correct_share", float("nan")), "correct_kept": p.get("correct_share_kept", float("nan"))})
    return rows, summary, wall


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("mode", nargs="?", default="full", choices=["small", "full"])
    ap.add_argument("--features", default="sift", choices=["sift", "surf", "both"])
    ap.add_argument("--json", help="write every figure here")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([BIN, "pairs", "--scene", args.scene, "--out", tmp], check=True, capture_output=True)
        pairs = [l.split() for l in open(os.path.join(tmp, "pairs_test.txt")).read().splitlines()[3:] if l.strip()]
        kinds = pair_kinds(args.scene)
        results = {}
        cv_rows, ft, pt = run_opencv(args.scene, args.mode, pairs)
        results["OpenCV " + cv2.__version__ + " SIFT"] = (cv_rows, (ft + pt) / len(pairs), ft, pt)
        ours = ["sift", "surf"] if args.features == "both" else [args.features]
        for f in ours:
            rows, summary, wall = run_ours(args.scene, args.mode, f, tmp)
            results["rpnet-gpu " + f.upper()] = (rows, summary["seconds_per_pair"], None, None)
    print(f"{len(pairs)} test pairs of {args.scene}, mode {args.mode}, one thread each, features once per frame")
    print(f"{'':<24}{'T (m)':>8}{'R (deg)':>10}{'dir (deg)':>11}{'failures':>10}{'correct':>9}{'kept':>7}{'s/pair':>9}")
    report = {"scene": args.scene, "mode": args.mode, "pairs": len(pairs), "methods": {}}
    for name, (rows, spp, ft, pt) in results.items():
        s = summarise(rows)
        ca = median([r["correct_all"] for r in rows if not np.isnan(r["correct_all"])])
        ck = median([r["correct_kept"] for r in rows if not np.isnan(r["correct_kept"])])
        print(f"{name:<24}{s['t']:>8.2f}{s['r']:>10.2f}{s['d']:>11.1f}{s['failures']:>10}{100 * ca:>8.0f}%{100 * ck:>6.0f}%{spp:>9.3f}")
        report["methods"][name] = {"summary": s, "correct_share_median": ca, "correct_share_kept_median": ck, "seconds_per_pair": spp,
                                   "feature_seconds": ft, "pair_seconds": pt}
    if kinds:
        print("\nmedian rotation error (deg) / failures by pair kind")
        names = list(results)
        all_kinds = ["easy", "textureless", "repetitive", "strong-turn", "low-overlap"]
        print(f"{'kind':<14}{'pairs':>6}" + "".join(f"{n:>26}" for n in names))
        for k in all_kinds:
            sel = [i for i, p in enumerate(pairs) if kinds.get((p[0], p[8])) == k]
            if not sel:
                continue
            cells = []
            for n in names:
                rows = results[n][0]
                s = summarise([rows[i] for i in sel])
                cells.append(f"{s['r']:.2f} / {s['failures']}")
                report["methods"][n].setdefault("by_kind", {})[k] = s
            print(f"{k:<14}{len(sel):>6}" + "".join(f"{c:>26}" for c in cells))
    if args.json:
        json.dump(report, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    sys.exit(main())
