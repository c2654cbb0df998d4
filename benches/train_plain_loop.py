"""The baseline of benches/train.sh: a plain PyTorch loop over the very run folder `rgbt-label train`
prepared (RUN/cache, RUN/spec.json) doing the same work per epoch as the trainer rgbt-label drives
(the same model, optimiser, loss with class weights, batch, augmentation or the fusion stage's cached
RGB stream; the held-out frames predicted before training and after each epoch, the weights saved), without rgbt-label:
no JSON events, no Rust scoring, no model_best bookkeeping. Prints the seconds of each epoch.

    PYTHONPATH=RUN/trainer python benches/train_plain_loop.py RUN EPOCHS OUT
"""

import json
import os
import sys
import time

import torch
import torch.nn.functional as F

from rgbt_trainer import checkpoint, data, train


def main(run_dir: str, epochs: int, out_dir: str) -> None:
    spec = json.load(open(os.path.join(run_dir, "spec.json")))
    torch.manual_seed(int(spec.get("seed", 0)))
    arch, classes, batch = spec["arch"], int(spec["classes"]), int(spec.get("batch", 2))
    model = train.build(arch, classes)
    fusion = arch == "pstnet" and spec.get("stage") == "fusion"
    if fusion:
        train.freeze_rgb_stream(model)
    cache = os.path.join(run_dir, "cache")
    frames = data.Frames(cache, spec["train"], classes, spec.get("augment", {}))
    held_out = data.Frames(cache, spec["val"], classes, None)
    rgb_cache = None
    if fusion:
        rgb_cache = os.path.join(run_dir, "cache", "rgb")  # rgbt-label's, reused as its own runs reuse it
        train.fill_rgb_cache(model, frames, held_out, rgb_cache, "cpu", batch, print)
        frames = data.FusionFrames(frames, rgb_cache, 0.5)
    optimiser = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=float(spec["lr"]))
    weights = torch.tensor(spec["class_weights"], dtype=torch.float32) if spec.get("class_weights") else None
    loader = torch.utils.data.DataLoader(frames, batch_size=batch, shuffle=True)
    os.makedirs(out_dir, exist_ok=True)
    # rgbt-label scores the initial weights first (its epoch 0): so does the baseline.
    train.predict_held_out(model, arch, held_out, os.path.join(out_dir, "val_000"), "cpu", batch, rgb_cache)
    for epoch in range(1, epochs + 1):
        started = time.time()
        model.train()
        if fusion:
            model.rgb_net.eval()
        for b in loader:
            x, y = b[0], b[-1]
            r = b[1] if len(b) == 3 else None
            loss = F.cross_entropy(train.forward(model, arch, x, r), y, weight=weights, ignore_index=data.IGNORE)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        train.predict_held_out(model, arch, held_out, os.path.join(out_dir, f"val_{epoch:03d}"), "cpu", batch, rgb_cache)
        checkpoint.save_atomic(model.state_dict(), os.path.join(out_dir, f"epoch_{epoch:03d}.pth"))
        print(f"epoch {epoch}: {time.time() - started:.2f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
