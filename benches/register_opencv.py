#!/usr/bin/env python3
"""Baseline for benches/register.rs: the same registration steps with OpenCV and numpy, on the files
the Rust bench writes to target/bench-register/ (run it first), with OpenCV on 2 threads:

    python3 benches/register_opencv.py [--repeat 20]

- rays: cv2.undistortPoints of every RGB pixel (iterated to 1e-6 px, as the Rust side);
- map: P = Z * ray, R P + t, cv2.fisheye.projectPoints, a z-buffer by np.minimum.at over the four
  cells a bilinear sample reads, the visibility test (without the Rust side's per-pixel slope
  term, a few more vector operations: the baseline is, if anything, favoured);
- apply_u8 / apply_u16: cv2.remap with float maps, INTER_LINEAR;
- telea: cv2.inpaint(img, img == 0, 10, INPAINT_TELEA) of the bench's telea_holes.png (the real
  PST900 frame's thermal where ../shared is present).
Prints the median of each step in milliseconds.
"""
import argparse
import json
import os
import statistics
import time

import cv2
import numpy as np

ROOT = os.path.join(os.path.dirname(__file__), "..", "target", "bench-register")


def median_ms(f, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    cv2.setNumThreads(2)
    calib = json.load(open(os.path.join(ROOT, "calib.json")))
    depth = cv2.imread(os.path.join(ROOT, "depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
    t8 = cv2.imread(os.path.join(ROOT, "thermal8.png"), cv2.IMREAD_UNCHANGED)
    t16 = cv2.imread(os.path.join(ROOT, "thermal16.png"), cv2.IMREAD_UNCHANGED)
    krgb, drgb = np.array(calib["rgb"]["K"]), np.array(calib["rgb"]["D"])
    kt, dt = np.array(calib["thermal"]["K"]), np.array(calib["thermal"]["D"])
    r, t = np.array(calib["thermal_from_rgb"]["R"]), np.array(calib["thermal_from_rgb"]["t"])
    h, w = depth.shape
    tw, th = calib["thermal"]["size"]
    uv = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), -1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-6)

    def rays():
        return cv2.undistortPoints(uv, krgb, drgb, criteria=crit).reshape(-1, 2)

    ray = rays()
    z = depth.reshape(-1) / calib["depth_scale"]

    def build():
        valid = z > 0
        p = np.column_stack([ray[:, 0] * z, ray[:, 1] * z, z])[valid]
        pt = p @ r.T + t
        front = pt[:, 2] > 1e-6
        q, _ = cv2.fisheye.projectPoints(pt[front].reshape(-1, 1, 3), np.zeros((3, 1)), np.zeros((3, 1)), kt, dt)
        q = q.reshape(-1, 2)
        dist = np.linalg.norm(pt[front], axis=1).astype(np.float32)
        inside = (q[:, 0] >= 0) & (q[:, 1] >= 0) & (q[:, 0] <= tw - 1) & (q[:, 1] <= th - 1)
        q, dist = q[inside], dist[inside]
        zbuf = np.full(th * tw, np.inf, dtype=np.float32)
        x0 = np.minimum(np.floor(q[:, 0]).astype(np.int64), tw - 1)
        y0 = np.minimum(np.floor(q[:, 1]).astype(np.int64), th - 1)
        for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
            np.minimum.at(zbuf, np.minimum(y0 + dy, th - 1) * tw + np.minimum(x0 + dx, tw - 1), dist)
        cx = np.minimum(np.rint(q[:, 0]).astype(np.int64), tw - 1)
        cy = np.minimum(np.rint(q[:, 1]).astype(np.int64), th - 1)
        tol = np.maximum(0.02, 0.03 * dist)
        visible = dist <= zbuf[cy * tw + cx] + tol
        mapx = np.full(h * w, -1.0, dtype=np.float32)
        mapy = np.full(h * w, -1.0, dtype=np.float32)
        idx = np.flatnonzero(valid)[front][inside][visible]
        mapx[idx], mapy[idx] = q[visible, 0], q[visible, 1]
        return mapx.reshape(h, w), mapy.reshape(h, w)

    mapx, mapy = build()
    results = {
        "rays": median_ms(rays, args.repeat),
        "map": median_ms(build, args.repeat),
        "apply_u8": median_ms(lambda: cv2.remap(t8, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT), args.repeat),
        "apply_u16": median_ms(lambda: cv2.remap(t16, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT), args.repeat),
    }
    holes = cv2.imread(os.path.join(ROOT, "telea_holes.png"), cv2.IMREAD_UNCHANGED)
    results["telea"] = median_ms(
        lambda: cv2.inpaint(holes, (holes == 0).astype(np.uint8), 10, cv2.INPAINT_TELEA), args.repeat
    )
    print(f"OpenCV {cv2.__version__}, numpy {np.__version__}, 2 threads, median of {args.repeat}")
    for k, v in results.items():
        print(f"{k:10s} {v:8.1f} ms")


if __name__ == "__main__":
    main()
