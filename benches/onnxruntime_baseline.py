#!/usr/bin/env python3
"""Baseline for benches/models.rs: Python onnxruntime on the ONNX graph `rgbt-label export-onnx`
writes, 2 intra-op threads, median of --repeat runs on a 1 x C x H x W input.

    cargo bench --bench models      # also writes target/bench-graphs/{pstnet,pstnet-rgb,mfnet}.onnx
    python3 benches/onnxruntime_baseline.py target/bench-graphs/*.onnx --repeat 10
"""
import argparse
import statistics
import time

import numpy as np
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("models", nargs="+")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    for model in args.models:
        run(model, args)


def run(model, args):
    import resource

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = args.threads
    opts.inter_op_num_threads = 1
    t0 = time.perf_counter()
    session = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    load = time.perf_counter() - t0
    inp = session.get_inputs()[0]
    x = (np.arange(np.prod(inp.shape)) * 7919 % 255).astype(np.float32).reshape(inp.shape) / 255.0
    session.run(None, {inp.name: x})
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        session.run(None, {inp.name: x})
        times.append(time.perf_counter() - t)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{model}: onnxruntime {ort.__version__}, {args.threads} threads, input {inp.shape}")
    print(f"  load {load * 1000:.1f} ms, inference median {statistics.median(times) * 1000:.1f} ms over {args.repeat} runs, "
          f"peak RSS so far {rss:.0f} MB")


if __name__ == "__main__":
    main()
