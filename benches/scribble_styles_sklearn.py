#!/usr/bin/env python3
"""The scikit-learn side of the scribble-style bench (docs/PERFORMANCE.md): the same frames and the
very same scribbles as `cargo bench --no-default-features --bench scribble_styles`, through the
SciPy + scikit-learn pipeline of benches/forest_sklearn.py (ilastik's 96 float features, 48 trees,
depth 24, sqrt features per split, balanced class weights), with RGB-only and RGB + thermal
features. Prints per style the mean mIoU of both sides and writes target/scribble-styles/sklearn.json.

    python3 benches/scribble_styles_sklearn.py [--manifest target/scribble-styles/manifest.json] [--frames a,b]

Not in the test path; needs numpy, scipy, pillow, scikit-learn (e.g. a venv:
`python3 -m venv V && V/bin/pip install numpy scipy pillow scikit-learn`).
"""
import argparse
import json
import os
import statistics
import sys
import time
from collections import defaultdict

import numpy as np
from PIL import Image
from sklearn.ensemble import RandomForestClassifier

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from forest_sklearn import features  # noqa: E402  (one feature definition for both sklearn benches)


def miou(labels, prediction, classes):
    ious = []
    for c in range(classes):
        inter = np.sum((labels == c) & (prediction == c))
        union = np.sum((labels == c) | (prediction == c))
        if union:
            ious.append(inter / union)
    return float(np.mean(ious))


def main():
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    ap = argparse.ArgumentParser()
    ap.add_argument("--manifest", default=os.path.join(root, "target/scribble-styles/manifest.json"))
    ap.add_argument("--frames", help="comma-separated frame names (default: all in the manifest)")
    args = ap.parse_args()
    manifest = json.load(open(args.manifest))
    wanted = set(args.frames.split(",")) if args.frames else None
    out_path = os.path.join(os.path.dirname(args.manifest), "sklearn.json")
    done = {}
    if os.path.exists(out_path):
        for r in json.load(open(out_path)):
            done[(r["frame"], r["scribbles"])] = r
    results = []
    started = time.perf_counter()
    for frame in manifest["frames"]:
        if wanted and frame["name"] not in wanted:
            continue
        runs = [r for r in manifest["runs"] if r["frame"] == frame["name"]]
        todo = [r for r in runs if (frame["name"], r["scribbles"]) not in done]
        if todo:
            rgb = np.asarray(Image.open(frame["rgb"]).convert("RGB"), dtype=np.float32) / 255.0
            thermal = np.asarray(Image.open(frame["thermal"]), dtype=np.float32) / 255.0
            both = features([rgb[..., 0], rgb[..., 1], rgb[..., 2], thermal]).astype(np.float32)
            sets = {"rgb": both[:, :72], "both": both}
        labels = np.asarray(Image.open(frame["labels"])).reshape(-1)
        for run in runs:
            key = (frame["name"], run["scribbles"])
            if key in done:
                results.append(done[key])
                continue
            scribbles = np.asarray(Image.open(run["scribbles"])).reshape(-1)
            annotated = scribbles != 255
            r = {"frame": frame["name"], "scribbles": run["scribbles"], "style": run["style"], "budget": run["budget"],
                 "seed": run["seed"]}
            for name, x in sets.items():
                forest = RandomForestClassifier(n_estimators=48, max_depth=24, max_features="sqrt",
                                                class_weight="balanced", n_jobs=2, random_state=1)
                forest.fit(x[annotated], scribbles[annotated])
                prediction = forest.classes_[np.argmax(forest.predict_proba(x), axis=1)]
                r["sklearn_" + name] = miou(labels, prediction, frame["classes"])
            print(f"{frame['name']:<16} {run['style']:<10} {run['budget']:<6} seed {run['seed']}: "
                  f"sklearn rgb {r['sklearn_rgb']:.4f} both {r['sklearn_both']:.4f}", flush=True)
            results.append(r)
            done[key] = r
            json.dump(list(done.values()), open(out_path, "w"), indent=1)
    print(f"({time.perf_counter() - started:.0f} s)")
    ours = {(r["frame"], r["scribbles"]): r for r in manifest["runs"]}
    variants = [v for v in ("rgb", "thermal", "unaligned", "both", "auto") if any(v in r for r in manifest["runs"])]

    def table(title, keep):
        by_style = defaultdict(lambda: defaultdict(list))
        for r in results:
            if not keep(r):
                continue
            o = ours.get((r["frame"], r["scribbles"]), {})
            for v in variants:
                if v in o:
                    by_style[r["style"]][v].append(o[v])
            for v in ("sklearn_rgb", "sklearn_both"):
                by_style[r["style"]][v].append(r[v])
        if not by_style:
            return
        print(f"\n{title}")
        print("| style | " + " | ".join(f"ours {v}" for v in variants) + " | sklearn RGB | sklearn RGB+T | best sklearn |")
        print("|---" * (len(variants) + 4) + "|")
        means = []
        for style, cols in by_style.items():
            m = {k: statistics.mean(v) for k, v in cols.items()}
            best = max(m["sklearn_rgb"], m["sklearn_both"])
            cells = [f"{m[v]:.4f}" if v in m else "" for v in variants]
            print(f"| {style} | " + " | ".join(cells) + f" | {m['sklearn_rgb']:.4f} | {m['sklearn_both']:.4f} | {best:.4f} |")
            means.append(m)
        if len(means) > 1:
            cells = [f"{statistics.mean(m[v] for m in means):.4f}" if all(v in m for m in means) else "" for v in variants]
            print("| mean over styles | " + " | ".join(cells) + " | | | |")

    for name in sorted({r["frame"] for r in results}):
        table(f"{name} (mean over budgets and seeds)", lambda r, n=name: r["frame"] == n)
    table("all frames (mean over frames, budgets and seeds)", lambda r: True)


if __name__ == "__main__":
    main()
