#!/usr/bin/env python3
"""Runs an exported ONNX model with onnxruntime and compares it with `rpnet-gpu predict` on
the same photos: the agreement of the export, recorded in docs/EXPERIMENTS.md.

  scripts/onnx_check.py --bin target/release/rpnet-gpu --checkpoint RUN/last.safetensors \
      --onnx model.onnx [--branch branch.onnx] --scene rpnet-data/synthetic [--pairs 40]

The test photos are first resized here to the model's short side (PIL, bilinear), so both
pipelines read the same pixels and the comparison is of the networks alone; the ONNX side
then follows the preprocessing in the model's metadata (centre crop, BGR, 0-255).
Needs: pip install onnxruntime pillow numpy.
"""
import argparse
import csv
import os
import subprocess
import sys
import tempfile

import numpy as np
import onnxruntime as ort
from PIL import Image


def metadata(session):
    return session.get_modelmeta().custom_metadata_map


def centre_crop_bgr(path, crop):
    img = np.asarray(Image.open(path).convert("RGB"), dtype=np.float32)
    h, w, _ = img.shape
    y, x = (h - crop) // 2, (w - crop) // 2
    return img[y : y + crop, x : x + crop, ::-1].transpose(2, 0, 1).copy()


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def relative(ca, qa, cb, qb):
    """T12 = R2 (c1 - c2), q12 = q2 conj(q1), for unit quaternions (w first)."""
    conj = lambda q: q * np.array([1, -1, -1, -1])
    v = np.concatenate([[0.0], ca - cb])
    return qmul(qmul(qb, v), conj(qb))[1:], qmul(qb, conj(qa))


def angle_deg(q1, q2):
    d = abs(float(np.dot(q1 / np.linalg.norm(q1), q2 / np.linalg.norm(q2))))
    return np.degrees(2 * np.arccos(min(1.0, d)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", required=True)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--onnx", required=True, help="a Siamese graph exported with --pairs 1")
    ap.add_argument("--branch", help="a branch graph of the same checkpoint, checked too")
    ap.add_argument("--scene", required=True)
    ap.add_argument("--pairs", type=int, default=40)
    a = ap.parse_args()

    session = ort.InferenceSession(a.onnx, providers=["CPUExecutionProvider"])
    meta = metadata(session)
    short, crop = int(meta["short_side"]), int(meta["crop"])
    frames = [l.split()[0] for l in open(os.path.join(a.scene, "dataset_test.txt")).read().splitlines()[3:] if l.strip()]
    pairs = [(frames[i], frames[i + 3]) for i in range(0, len(frames) - 3, 2)][: a.pairs]

    with tempfile.TemporaryDirectory() as tmp:
        resized = {}
        for name in sorted({f for p in pairs for f in p}):
            img = Image.open(os.path.join(a.scene, name)).convert("RGB")
            w, h = img.size
            size = (round(w * short / h), short) if w >= h else (short, round(h * short / w))
            out = os.path.join(tmp, name.replace("/", "_"))
            img.resize(size, Image.BILINEAR).save(out)
            resized[name] = out
        listing = os.path.join(tmp, "pairs.txt")
        with open(listing, "w") as f:
            for x, y in pairs:
                f.write(f"{resized[x]} {resized[y]}\n")
        ours_csv = os.path.join(tmp, "ours.csv")
        subprocess.run([a.bin, "predict", "--checkpoint", a.checkpoint, "--pairs", listing, "--out", ours_csv], check=True, stderr=subprocess.DEVNULL)
        ours = list(csv.DictReader(open(ours_csv)))
        branch = ort.InferenceSession(a.branch, providers=["CPUExecutionProvider"]) if a.branch else None

        dt, dq, bt, bq, scale = [], [], [], [], []
        for (x, y), row in zip(pairs, ours):
            ia, ib = centre_crop_bgr(resized[x], crop)[None], centre_crop_bgr(resized[y], crop)[None]
            t, q = session.run(["translation", "rotation"], {"image_a": ia, "image_b": ib})
            t, q = t[0].astype(np.float64), q[0].astype(np.float64)
            mine_t = np.array([float(row[k]) for k in ("tx_m", "ty_m", "tz_m")])
            mine_q = np.array([float(row[k]) for k in ("qw", "qx", "qy", "qz")])
            dt.append(np.linalg.norm(t - mine_t))
            dq.append(angle_deg(q, mine_q))
            scale.append(np.linalg.norm(mine_t))
            if branch:
                c, r = branch.run(["position", "rotation"], {"image": np.concatenate([ia, ib])})
                bt_, bq_ = relative(c[0].astype(np.float64), r[0].astype(np.float64), c[1].astype(np.float64), r[1].astype(np.float64))
                bt.append(np.linalg.norm(bt_ - mine_t))
                bq.append(angle_deg(bq_, mine_q))

    print(f"onnxruntime {ort.__version__}, {len(dt)} pairs, crop {crop} from short side {short}, median |T| {np.median(scale):.3f} m")
    print(f"siamese graph vs predict: |T diff| max {max(dt):.2e} m, median {np.median(dt):.2e} m; rotation diff max {max(dq):.2e} deg")
    if branch:
        print(f"branch graph vs predict:  |T diff| max {max(bt):.2e} m, median {np.median(bt):.2e} m; rotation diff max {max(bq):.2e} deg")
    ok = max(dt) < 1e-3 * max(1.0, np.median(scale)) and max(dq) < 1e-2 and (not branch or (max(bt) < 1e-3 * max(1.0, np.median(scale)) and max(bq) < 1e-2))
    print("agree" if ok else "DISAGREE")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
