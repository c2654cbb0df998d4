#!/usr/bin/env python3
"""Baseline for benches/models.rs: Python onnxruntime on the ONNX graph `rgbt-label export-onnx`
writes, 2 intra-op threads, median of --repeat runs on a 1 x C x H x W input.

    rgbt-label export-onnx --arch mfnet --weights MFNet_final_legacy.pth --out /tmp/mfnet.onnx
    python3 benches/onnxruntime_baseline.py /tmp/mfnet.onnx --repeat 20
"""
import argparse
import statistics
import time

import numpy as np
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = args.threads
    opts.inter_op_num_threads = 1
    t0 = time.perf_counter()
    session = ort.InferenceSession(args.model, opts, providers=["CPUExecutionProvider"])
    load = time.perf_counter() - t0
    inp = session.get_inputs()[0]
    x = (np.arange(np.prod(inp.shape)) * 7919 % 255).astype(np.float32).reshape(inp.shape) / 255.0
    session.run(None, {inp.name: x})
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        session.run(None, {inp.name: x})
        times.append(time.perf_counter() - t)
    print(f"onnxruntime {ort.__version__}, {args.threads} threads, input {inp.shape}")
    print(f"load {load * 1000:.1f} ms, inference median {statistics.median(times) * 1000:.1f} ms over {args.repeat} runs")


if __name__ == "__main__":
    main()
