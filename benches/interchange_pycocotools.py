"""Baseline for benches/interchange.sh: pycocotools on the objects of a COCO RLE export. Times (median
of --runs) `decode` of every annotation and painting the class ids into one map per image (what our
import does, minus reading and writing files), and `encode` of every object's mask from the decoded
masks (the RLE part of our export, minus finding the objects)."""

import argparse
import glob
import json
import os
import statistics
import time

import numpy as np
from pycocotools import mask as mu


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("export")
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    files = sorted(glob.glob(os.path.join(a.export, "annotations", "*.json")))
    t0 = time.perf_counter()
    data = [json.load(open(f)) for f in files]
    load = time.perf_counter() - t0
    anns = [(d, ann) for d in data for ann in d["annotations"]]
    sizes = {(id(d), im["id"]): (im["height"], im["width"]) for d in data for im in d["images"]}
    decode_t, encode_t = [], []
    masks = []
    for _ in range(a.runs):
        t0 = time.perf_counter()
        maps = {}
        masks = []
        for d, ann in anns:
            key = (id(d), ann["image_id"])
            if key not in maps:
                maps[key] = np.zeros(sizes[key], np.uint8)
            m = mu.decode(ann["segmentation"])
            maps[key][m.astype(bool)] = ann["category_id"]
            masks.append(m)
        decode_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for m in masks:
            mu.encode(np.asfortranarray(m))
        encode_t.append(time.perf_counter() - t0)
    print(f"pycocotools: {len(anns)} objects in {len(sizes)} images; json.load {load:.2f} s; "
          f"decode + paint {statistics.median(decode_t):.2f} s; encode {statistics.median(encode_t):.2f} s (medians of {a.runs})")


if __name__ == "__main__":
    main()
