#!/usr/bin/env python3
"""Writes tests/fixtures/colmap/: a small COLMAP model written by COLMAP itself (pycolmap),
in the text format (txt/) and the binary one (bin/), with one camera of each model the
importer accepts, 2D observations and 3D points, and expected.json holding each image's
camera centre and world-to-camera quaternion as COLMAP computes them.

The Rust tests read these files with our own reader and compare: an oracle that is not our
own writer. Run: python3 -m venv v && v/bin/pip install pycolmap numpy && v/bin/python this.
"""
import json
import os
import sys

import numpy as np
import pycolmap

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "colmap")
rec = pycolmap.Reconstruction()
cameras = [
    pycolmap.Camera(model="SIMPLE_PINHOLE", width=64, height=48, params=[50, 32, 24], camera_id=1),
    pycolmap.Camera(model="PINHOLE", width=64, height=48, params=[50, 52, 32, 24], camera_id=2),
    pycolmap.Camera(model="SIMPLE_RADIAL", width=64, height=48, params=[50, 32, 24, 0.01], camera_id=3),
    pycolmap.Camera(model="RADIAL", width=64, height=48, params=[50, 32, 24, 0.01, -0.002], camera_id=7),
]
for c in cameras:
    rec.add_camera_with_trivial_rig(c)
rng = np.random.default_rng(1)
names = ["walk1/img0.png", "walk2/img1.png", "walk1/img2.png", "walk2/img3.png", "walk3/img4.png", "walk3/img5.png"]
for i, name in enumerate(names):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    pose = pycolmap.Rigid3d(pycolmap.Rotation3d(q), rng.normal(size=3) * 3)
    image = pycolmap.Image(name=name, camera_id=cameras[i % 4].camera_id, image_id=10 + i)
    image.points2D = [pycolmap.Point2D(rng.uniform(0, 48, size=2)) for _ in range(3)]
    rec.add_image_with_trivial_frame(image, pose)
for k in range(5):
    track = pycolmap.Track()
    track.add_element(10 + k, 0)
    track.add_element(11 + k, 1)
    rec.add_point3D(rng.normal(size=3), track, np.array([200, 100, 50], dtype=np.uint8))
for form in ["txt", "bin"]:
    os.makedirs(os.path.join(out, form), exist_ok=True)
rec.write_text(os.path.join(out, "txt"))
rec.write_binary(os.path.join(out, "bin"))
expected = {
    "points": rec.num_points3D(),
    "images": [
        {
            "name": img.name,
            "camera_id": img.camera_id,
            "centre": img.projection_center().tolist(),
            # pycolmap stores xyzw; the files and the Cambridge layout are w-first.
            "wxyz": [float(x) for x in np.roll(img.cam_from_world().rotation.quat, 1)],
        }
        for img in sorted(rec.images.values(), key=lambda i: i.name)
    ],
}
with open(os.path.join(out, "expected.json"), "w") as f:
    json.dump(expected, f, indent=1)
print("wrote", out, "with pycolmap", pycolmap.__version__)
