#!/usr/bin/env python3
"""Baseline for benches/segment.rs: the same decoder files through Python onnxruntime, as the
Segment Anything ONNX example runs them (all outputs, `masks` upscaled to the 1280 x 720 frame by
the graph), 2 threads, median of 50 runs after 5 warm-ups, on a random embedding of the decoder's
size. Run in the same session as the Rust bench:

    RGBT_SAM_MODELS=DIR python3 benches/segment_onnxruntime_baseline.py
"""
import os
import statistics
import time

import numpy as np
import onnxruntime as ort

models = os.environ.get("RGBT_SAM_MODELS", os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "sam"))
names = ["sam_vit_b", "mobilesam_vit_t"] if "RGBT_SAM_MODELS" in os.environ else ["sam", "mobilesam"]
for name in names:
    path = os.path.join(models, f"{name}_decoder.onnx")
    options = ort.SessionOptions()
    options.intra_op_num_threads = 2
    session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
    shape = [d for d in session.get_inputs()[0].shape]
    embedding = np.random.default_rng(0).standard_normal(shape).astype(np.float32)
    prompts = {
        "click": (np.array([[[440.0, 280.0], [0.0, 0.0]]], np.float32), np.array([[1, -1]], np.float32)),
        "box": (np.array([[[304.0, 144.0], [576.0, 416.0]]], np.float32), np.array([[2, 3]], np.float32)),
    }
    for prompt, (coords, labels) in prompts.items():
        feeds = {
            "image_embeddings": embedding, "point_coords": coords, "point_labels": labels,
            "mask_input": np.zeros((1, 1, 4 * shape[2], 4 * shape[3]), np.float32),
            "has_mask_input": np.zeros(1, np.float32), "orig_im_size": np.array([720, 1280], np.float32),
        }
        for _ in range(5):
            session.run(None, feeds)
        times = []
        for _ in range(50):
            t = time.perf_counter()
            session.run(None, feeds)
            times.append(time.perf_counter() - t)
        print(f"{name} {prompt}: median {1e3 * statistics.median(times):.1f} ms (python onnxruntime {ort.__version__}, all outputs)")
