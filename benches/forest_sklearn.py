#!/usr/bin/env python3
"""Baseline for the pixel-classifier benchmark: the same pipeline as rgbt-label's `learn` module in
SciPy + scikit-learn, timed in-process (median of --repeat runs, 2 threads).

Features per channel (R, G, B, thermal in [0, 1]) and scale (0.7, 1, 1.6, 3.5, 5, 10): Gaussian
smoothing, gradient magnitude, Laplacian of Gaussian, difference of Gaussians (this scale minus the
previous one) -- 96 features as ilastik computes them; a random forest of 48 trees, depth 24,
sqrt(features) per split, balanced class weights; prediction of every pixel.

    python3 benches/forest_sklearn.py --rgb RGB.png --thermal T.png --scribbles S.png [--labels L.png]

S.png is a scribble image (255 = not annotated), e.g. written by
`rgbt-label learn PATH --scribbles protocol:1 --write-scribbles DIR`.
"""
import argparse
import statistics
import time

import numpy as np
from PIL import Image
from scipy import ndimage
from sklearn.ensemble import RandomForestClassifier

SCALES = [0.7, 1.0, 1.6, 3.5, 5.0, 10.0]


def features(channels):
    out = []
    for c in channels:
        previous = c
        for s in SCALES:
            g = ndimage.gaussian_filter(c, s, mode="mirror", truncate=3.0)
            out.append(g)
            out.append(ndimage.gaussian_gradient_magnitude(c, s, mode="mirror", truncate=3.0))
            out.append(ndimage.gaussian_laplace(c, s, mode="mirror", truncate=3.0))
            out.append(g - previous)
            previous = g
    return np.stack(out, axis=-1).reshape(-1, len(out))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rgb", required=True)
    ap.add_argument("--thermal", required=True)
    ap.add_argument("--scribbles", required=True)
    ap.add_argument("--labels")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--trees", type=int, default=48)
    args = ap.parse_args()
    rgb = np.asarray(Image.open(args.rgb).convert("RGB"), dtype=np.float32) / 255.0
    thermal = np.asarray(Image.open(args.thermal), dtype=np.float32) / 255.0
    scribbles = np.asarray(Image.open(args.scribbles)).reshape(-1)
    channels = [rgb[..., 0], rgb[..., 1], rgb[..., 2], thermal]
    times = {"features": [], "train": [], "predict": [], "total": []}
    prediction = None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        x = features(channels).astype(np.float32)
        t1 = time.perf_counter()
        annotated = scribbles != 255
        forest = RandomForestClassifier(
            n_estimators=args.trees, max_depth=24, max_features="sqrt", class_weight="balanced", n_jobs=2, random_state=1
        )
        forest.fit(x[annotated], scribbles[annotated])
        t2 = time.perf_counter()
        prediction = forest.classes_[np.argmax(forest.predict_proba(x), axis=1)]
        t3 = time.perf_counter()
        for k, v in (("features", t1 - t0), ("train", t2 - t1), ("predict", t3 - t2), ("total", t3 - t0)):
            times[k].append(v)
    h, w = thermal.shape
    print(f"{w}x{h}, {int((scribbles != 255).sum())} scribbled pixels, {args.trees} trees, {args.repeat} runs")
    for k, v in times.items():
        print(f"{k:9s} median {statistics.median(v) * 1000:8.1f} ms")
    if args.labels:
        labels = np.asarray(Image.open(args.labels)).reshape(-1)
        ious = []
        for c in np.union1d(np.unique(labels), np.unique(prediction)):
            inter = np.sum((labels == c) & (prediction == c))
            union = np.sum((labels == c) | (prediction == c))
            ious.append(inter / union)
        print("per-class IoU", " ".join(f"{v:.4f}" for v in ious), f"mIoU {np.mean(ious):.4f}")


if __name__ == "__main__":
    main()
