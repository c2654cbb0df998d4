"""Baseline for benches/interchange.sh, on the same 1,000 frames: pycocotools (with NumPy, SciPy
and Pillow) doing what our export and import do, in Python as a team would script it.

* encode: `mask.encode` of every object's mask, the masks given (the RLE step alone);
* decode + paint: `mask.decode` of every annotation of our COCO RLE export and painting its class
  into one id map per image (the decoding step alone);
* export pipeline: read each label PNG (Pillow), find the 8-connected pieces of each class
  (`scipy.ndimage.label`), encode each, area and bbox, write the JSON;
* import pipeline: load the JSON, decode and paint, write each id map as a PNG (Pillow).

Medians of --runs; the files are in the page cache (the same as for our commands)."""

import argparse
import glob
import json
import os
import statistics
import time

import numpy as np
from PIL import Image
from pycocotools import mask as mu
from scipy import ndimage


def median_time(runs, fn):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("export", help="our COCO RLE export")
    ap.add_argument("dataset", help="the dataset it was exported from")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--scratch", default="/tmp/ixbench-py")
    a = ap.parse_args()
    files = sorted(glob.glob(os.path.join(a.export, "annotations", "*.json")))
    data = [json.load(open(f)) for f in files]
    anns = [(d, ann) for d in data for ann in d["annotations"]]
    sizes = {(id(d), im["id"]): (im["height"], im["width"]) for d in data for im in d["images"]}
    masks = [mu.decode(ann["segmentation"]) for _, ann in anns]

    def decode_paint():
        maps = {}
        for d, ann in anns:
            key = (id(d), ann["image_id"])
            if key not in maps:
                maps[key] = np.zeros(sizes[key], np.uint8)
            maps[key][mu.decode(ann["segmentation"]).astype(bool)] = ann["category_id"]
        return maps

    def encode():
        for m in masks:
            mu.encode(np.asfortranarray(m))

    labels = sorted(glob.glob(os.path.join(a.dataset, "*", "labels", "*.png")))
    os.makedirs(a.scratch, exist_ok=True)

    def export_pipeline():
        out = []
        eight = np.ones((3, 3), bool)
        for n, path in enumerate(labels):
            lab = np.asarray(Image.open(path))
            for c in np.unique(lab):
                if c == 0:
                    continue
                pieces, count = ndimage.label(lab == c, structure=eight)
                for k in range(1, count + 1):
                    rle = mu.encode(np.asfortranarray((pieces == k).astype(np.uint8)))
                    out.append({"image_id": n + 1, "category_id": int(c), "iscrowd": 1, "area": int(mu.area(rle)),
                                "bbox": mu.toBbox(rle).tolist(),
                                "segmentation": {"size": rle["size"], "counts": rle["counts"].decode("ascii")}})
        json.dump({"annotations": out}, open(os.path.join(a.scratch, "out.json"), "w"))

    def import_pipeline():
        loaded = [json.load(open(f)) for f in files]
        for d in loaded:
            maps = {}
            for ann in d["annotations"]:
                key = ann["image_id"]
                if key not in maps:
                    im = next(i for i in d["images"] if i["id"] == key)
                    maps[key] = np.zeros((im["height"], im["width"]), np.uint8)
                maps[key][mu.decode(ann["segmentation"]).astype(bool)] = ann["category_id"]
            for key, m in maps.items():
                Image.fromarray(m).save(os.path.join(a.scratch, f"{key}.png"))

    print(f"pycocotools: {len(anns)} objects in {len(sizes)} images (medians of {a.runs})")
    print(f"  encode only        {median_time(a.runs, encode):7.2f} s")
    print(f"  decode + paint     {median_time(a.runs, decode_paint):7.2f} s")
    print(f"  export pipeline    {median_time(a.runs, export_pipeline):7.2f} s")
    print(f"  import pipeline    {median_time(a.runs, import_pipeline):7.2f} s")


if __name__ == "__main__":
    main()
