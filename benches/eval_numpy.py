#!/usr/bin/env python3
"""NumPy baseline for `rgbt-label eval` (pst900 convention): the same pairing by sorted order, the
same global confusion matrix and IoU = TP / (TP + FP + FN + 1e-15). Used only to measure the speed
ratio reported in docs/PERFORMANCE.md; needs numpy and pillow (not part of the test suite).

usage: eval_numpy.py PRED_DIR GT_DIR [CLASSES]
"""
import os
import sys

import numpy as np
from PIL import Image


def main():
    pred_dir, gt_dir = sys.argv[1], sys.argv[2]
    k = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    preds = sorted(f for f in os.listdir(pred_dir) if f.endswith(".png"))
    gts = sorted(f for f in os.listdir(gt_dir) if f.endswith(".png"))
    cf = np.zeros((k, k), dtype=np.int64)
    for p, g in zip(preds, gts):
        pred = np.asarray(Image.open(os.path.join(pred_dir, p)))
        gt = Image.open(os.path.join(gt_dir, g))
        if gt.size != (pred.shape[1], pred.shape[0]):
            gt = gt.resize((pred.shape[1], pred.shape[0]), Image.NEAREST)
        gt = np.asarray(gt)
        cf += np.bincount(gt.ravel().astype(np.int64) * k + pred.ravel(), minlength=k * k).reshape(k, k)
    tp = np.diag(cf).astype(np.float64)
    iou = tp / (cf.sum(0) + cf.sum(1) - tp + 1e-15)
    print(" ".join(f"{v:.4f}" for v in iou), f"{iou.mean():.4f}")


if __name__ == "__main__":
    main()
