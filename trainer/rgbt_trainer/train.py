"""The training loop rgbt-label drives: `python -m rgbt_trainer RUN` reads `RUN/spec.json`, trains,
and after every epoch writes the held-out frames' predictions (`RUN/val/epoch_NNN/<name>.png`, class
ids at network size) and the weights (`RUN/epochs/epoch_NNN.pth`, the authors' key names), then says
so on stdout. rgbt-label scores the predictions with its own evaluation code and keeps the best
checkpoint; the trainer never decides what "best" means.

Progress is one JSON object per line on stdout (`event`: start, info, step, epoch, stopped, done,
error). SIGINT / SIGTERM end the run after the current step; `RUN/state.pt` (weights, optimiser, the
last finished epoch, random states) lets the same command resume at the next epoch. Under `torchrun`
(WORLD_SIZE > 1) every process trains on its share of the frames (DistributedDataParallel, gloo on
the CPU, nccl on GPUs) and only rank 0 writes or reports.
"""

import json
import os
import random
import signal
import sys
import time

import torch
import torch.nn.functional as F

from . import checkpoint, data, models

STOP = {"asked": False}


def emit(event: str, **fields) -> None:
    print(json.dumps({"event": event, **fields}), flush=True)


def build(arch: str, classes: int) -> torch.nn.Module:
    if arch == "mfnet":
        return models.MFNet(classes)
    if arch == "pstnet-rgb":
        return models.RGBNet(classes)
    if arch == "pstnet":
        return models.FusionNet(classes)
    raise ValueError(f"unknown architecture {arch!r} (pstnet, pstnet-rgb, mfnet)")


def forward(model, arch: str, x, r=None):
    """The network on a batch; `r`: the frozen RGB stream's cached output (PSTNet's fusion stage)."""
    if r is not None:
        return model(x, r)
    return model(x[:, :3]) if arch == "pstnet-rgb" else model(x)


def load_initial(model, arch: str, path: str, say) -> None:
    """The initial weights (prefix-free names). Tensors whose shape differs (another class set) are
    left at their random start and named; a missing or unexpected key is an error."""
    given = checkpoint.read_safetensors(path)
    own = model.state_dict()
    unexpected = sorted(k for k in given if k not in own)
    missing = sorted(k for k in own if k not in given and not k.endswith("num_batches_tracked"))
    if unexpected or missing:
        raise ValueError(
            f"{path} is not a {arch} checkpoint: {len(missing)} keys missing (first {missing[:3]}), "
            f"{len(unexpected)} unexpected (first {unexpected[:3]})"
        )
    reset = sorted(k for k, v in given.items() if v.shape != own[k].shape)
    kept = {k: v.to(own[k].dtype) for k, v in given.items() if k not in reset}
    model.load_state_dict(kept, strict=False)
    if reset:
        say(f"another class set than the checkpoint's: {', '.join(reset)} start from random values")


def class_weights(spec, device):
    weights = spec.get("class_weights")
    return torch.tensor(weights, dtype=torch.float32, device=device) if weights else None


def predict_held_out(model, arch: str, frames: data.Frames, out_dir: str, device, batch: int, rgb_cache=None) -> None:
    tmp = out_dir + ".partial"
    os.makedirs(tmp, exist_ok=True)
    model.eval()
    with torch.no_grad():
        for start in range(0, len(frames), batch):
            names = frames.names[start : start + batch]
            x = torch.stack(frames.inputs[start : start + batch]).to(device)
            r = None
            if rgb_cache is not None:
                loaded = [torch.load(f"{rgb_cache}/{n}.pt", map_location="cpu", weights_only=True)[0] for n in names]
                r = torch.stack(loaded).float().to(device)
            ids = forward(model, arch, x, r).argmax(1)
            for name, one in zip(names, ids):
                data.write_label(f"{tmp}/{name}.png", one)
    if os.path.isdir(out_dir):
        # A stopped run's leftovers for this epoch.
        for f in os.listdir(out_dir):
            os.remove(os.path.join(out_dir, f))
        os.rmdir(out_dir)
    os.replace(tmp, out_dir)


def fill_rgb_cache(model, train: data.Frames, held_out: data.Frames, cache_dir: str, device, batch: int, say) -> None:
    """Computes the frozen RGB stream's output of every frame once, into `cache_dir/<name>.pt`: for a
    training frame, of the frame and of its mirror image as float16 (what a step learns from); for a
    held-out frame, of the frame alone in full precision, so that the epoch's scores are those of the
    network rgbt-label serves. A cache written for other RGB weights (its fingerprint differs) is
    emptied first; a resumed run reuses its cache."""
    os.makedirs(cache_dir, exist_ok=True)
    fingerprint = repr(float(sum(p.detach().double().sum() for p in model.rgb_net.parameters())))
    stamp = os.path.join(cache_dir, "fingerprint.txt")
    if not (os.path.exists(stamp) and open(stamp).read() == fingerprint):
        for f in os.listdir(cache_dir):
            os.remove(os.path.join(cache_dir, f))
    todo = [(frames, i, frames is train) for frames in (train, held_out) for i in range(len(frames))]
    todo = [t for t in todo if not os.path.exists(f"{cache_dir}/{t[0].names[t[1]]}.pt")]
    if not todo:
        return
    started = time.time()
    model.rgb_net.eval()
    with torch.no_grad():
        for start in range(0, len(todo), batch):
            part = todo[start : start + batch]
            x = torch.stack([frames.inputs[i] for frames, i, _ in part]).to(device)
            plain = model.rgb_features(x).cpu()
            for k, (frames, i, training) in enumerate(part):
                kept = plain[k : k + 1]
                if training:
                    mirrored = model.rgb_features(x[k : k + 1].flip(-1)).cpu()
                    kept = torch.cat([kept, mirrored]).half()
                checkpoint.save_atomic(kept, f"{cache_dir}/{frames.names[i]}.pt")
    with open(stamp + ".tmp", "w") as f:
        f.write(fingerprint)
    os.replace(stamp + ".tmp", stamp)
    say(f"frozen RGB stream: outputs of {len(todo)} frame(s) computed once and cached in {time.time() - started:.1f} s")


def freeze_rgb_stream(model) -> None:
    """The authors' second stage: the RGB stream is fixed (`requires_grad = False`) and stays in eval
    mode (its batch-norm statistics are not updated)."""
    for p in model.rgb_net.parameters():
        p.requires_grad = False
    model.rgb_net.eval()


def run(run_dir: str) -> int:
    with open(os.path.join(run_dir, "spec.json")) as f:
        spec = json.load(f)
    rank, world = int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))
    lead = rank == 0
    say = (lambda text: emit("info", text=text)) if lead else (lambda text: None)
    device = torch.device(spec.get("device", "cpu"))
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise RuntimeError("--device cuda was asked for, but PyTorch sees no CUDA GPU here")
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    if world > 1:
        torch.distributed.init_process_group("nccl" if device.type == "cuda" else "gloo")
    seed = int(spec.get("seed", 0))
    random.seed(seed + rank)
    torch.manual_seed(seed + rank)
    arch, classes = spec["arch"], int(spec["classes"])
    model = build(arch, classes)
    state_path = os.path.join(run_dir, "state.pt")
    resuming = os.path.exists(state_path)
    if resuming:
        pass  # the weights come from the state below
    elif spec.get("init"):
        load_initial(model, arch, os.path.join(run_dir, spec["init"]), say)
    else:
        say("no initial checkpoint: the network starts from random values (nothing is downloaded)")
    stage = spec.get("stage", "both")
    if arch == "pstnet" and stage == "fusion":
        freeze_rgb_stream(model)
        say("stage fusion: the RGB stream is frozen, as the authors trained it")
    model.to(device)
    cache = os.path.join(run_dir, "cache")
    train_frames = data.Frames(cache, spec["train"], classes, spec.get("augment", {}))
    held_out = data.Frames(cache, spec["val"], classes, None)
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimiser = torch.optim.Adam(trainable, lr=float(spec.get("lr", 1e-3)))
    first_epoch = 1
    if resuming:
        state = torch.load(state_path, map_location="cpu", weights_only=True)
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimiser"])
        torch.set_rng_state(state["torch_rng"])
        first_epoch = int(state["epoch"]) + 1
        say(f"resuming after epoch {state['epoch']}")
    # The fusion stage with the RGB stream frozen (its weights final: the initial or the resumed ones):
    # its outputs are computed once, cheap enough for a CPU; the flip is the augmentation that stays exact.
    rgb_cache = None
    if arch == "pstnet" and stage == "fusion" and spec.get("cache_rgb", True):
        rgb_cache = os.path.join(cache, "rgb")
        if lead:
            fill_rgb_cache(model, train_frames, held_out, rgb_cache, device, max(1, int(spec.get("batch", 2))), say)
        if world > 1:
            torch.distributed.barrier()
        flip = (spec.get("augment") or {}).get("flip", 0.5)
        train_frames = data.FusionFrames(train_frames, rgb_cache, flip)
        say("augmentation: horizontal flips (the RGB stream's cached outputs stay exact under them)")
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    sampler = torch.utils.data.distributed.DistributedSampler(train_frames, seed=seed) if world > 1 else None
    loader = torch.utils.data.DataLoader(
        train_frames, batch_size=int(spec.get("batch", 2)), shuffle=sampler is None, sampler=sampler, drop_last=False
    )
    epochs = int(spec.get("epochs", 10))
    weights = class_weights(spec, device)
    batch_val = max(1, int(spec.get("batch", 2)))
    val_root, epoch_root = os.path.join(run_dir, "val"), os.path.join(run_dir, "epochs")
    if lead:
        os.makedirs(val_root, exist_ok=True)
        os.makedirs(epoch_root, exist_ok=True)
        emit("start", arch=arch, classes=classes, train=len(train_frames), val=len(held_out), epochs=epochs,
             first_epoch=first_epoch, device=str(device), processes=world, torch=torch.__version__)
    lr = optimiser.param_groups[0]["lr"]
    if first_epoch == 1 and lead:
        # Epoch 0: the initial weights before any step, so the gain shows.
        started = time.time()
        predict_held_out(model, arch, held_out, os.path.join(val_root, "epoch_000"), device, batch_val, rgb_cache)
        checkpoint.save_atomic(checkpoint.authors_keys(arch, model.state_dict()), os.path.join(epoch_root, "epoch_000.pth"))
        emit("epoch", epoch=0, loss=None, lr=lr, seconds=time.time() - started, val="val/epoch_000",
             weights="epochs/epoch_000.pth")
    for epoch in range(first_epoch, epochs + 1):
        if sampler is not None:
            sampler.set_epoch(epoch)
        net.train()
        if arch == "pstnet" and stage == "fusion":
            model.rgb_net.eval()
        started, total, count = time.time(), 0.0, 0
        steps = len(loader)
        for step, batch in enumerate(loader, start=1):
            x, y = batch[0].to(device), batch[-1].to(device)
            r = batch[1].to(device) if len(batch) == 3 else None
            loss = F.cross_entropy(forward(net, arch, x, r), y, weight=weights, ignore_index=data.IGNORE)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += loss.item() * len(x)
            count += len(x)
            if lead:
                emit("step", epoch=epoch, step=step, steps=steps, loss=loss.item(), lr=lr, seconds=time.time() - started)
            if STOP["asked"]:
                if lead:
                    emit("stopped", epoch=epoch, resumes_at=epoch)
                return 0
        if world > 1:
            sums = torch.tensor([total, float(count)], device=device)
            torch.distributed.all_reduce(sums)
            total, count = float(sums[0]), int(sums[1])
        if lead:
            name = f"epoch_{epoch:03d}"
            predict_held_out(model, arch, held_out, os.path.join(val_root, name), device, batch_val, rgb_cache)
            checkpoint.save_atomic(checkpoint.authors_keys(arch, model.state_dict()), os.path.join(epoch_root, name + ".pth"))
            state = {"model": model.state_dict(), "optimiser": optimiser.state_dict(), "epoch": epoch,
                     "torch_rng": torch.get_rng_state()}
            checkpoint.save_atomic(state, state_path)
            emit("epoch", epoch=epoch, loss=total / max(count, 1), lr=lr, seconds=time.time() - started,
                 val=f"val/{name}", weights=f"epochs/{name}.pth")
        if world > 1:
            torch.distributed.barrier()
    if lead:
        emit("done", epochs=epochs)
    if world > 1:
        torch.distributed.destroy_process_group()
    return 0


def main(argv: list) -> int:
    if len(argv) != 2:
        print("usage: python -m rgbt_trainer RUN_DIR (rgbt-label train writes RUN_DIR/spec.json)", file=sys.stderr)
        return 2

    def ask_stop(signum, frame):
        STOP["asked"] = True

    signal.signal(signal.SIGINT, ask_stop)
    signal.signal(signal.SIGTERM, ask_stop)
    try:
        return run(argv[1])
    except Exception as e:  # reported to rgbt-label as a line it shows, with the exit status
        emit("error", text=f"{type(e).__name__}: {e}")
        return 1
