"""The frames rgbt-label prepared: `cache/<name>.input.png` (R, G, B and the thermal channel as
alpha, 8-bit, at the network's size, exactly as rgbt-label's pre-labelling feeds them before /255) and
`cache/<name>.label.png` (class ids, nearest-resized to that size). Augmentation (flips, crops, small
shifts) happens here, on the fly; labels of pixels an augmentation invents are `IGNORE`."""

import random

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

IGNORE = 255


def read_input(path: str) -> torch.Tensor:
    """4 x H x W float in [0, 1] from the RGBA PNG."""
    image = Image.open(path)
    if image.mode != "RGBA":
        raise ValueError(f"{path}: expected an RGBA PNG (R, G, B, thermal), found mode {image.mode}")
    array = np.asarray(image, dtype=np.uint8)
    return torch.from_numpy(array.copy()).permute(2, 0, 1).float() / 255.0


def read_label(path: str, classes: int) -> torch.Tensor:
    """H x W int64 class ids; an id outside the class set is an error naming the file."""
    image = Image.open(path)
    if image.mode not in ("L", "P"):
        raise ValueError(f"{path}: expected an 8-bit label PNG, found mode {image.mode}")
    array = np.asarray(image, dtype=np.uint8)
    bad = array[(array >= classes) & (array != IGNORE)]
    if bad.size:
        raise ValueError(f"{path}: label id {int(bad.max())} is outside the {classes} classes")
    return torch.from_numpy(array.astype(np.int64))


class Frames(torch.utils.data.Dataset):
    """The run's frames (inputs and labels read once, kept in memory: they are small at network size)."""

    def __init__(self, cache: str, names: list, classes: int, augment: dict | None):
        self.names = list(names)
        self.inputs = [read_input(f"{cache}/{n}.input.png") for n in self.names]
        self.labels = [read_label(f"{cache}/{n}.label.png", classes) for n in self.names]
        for n, x, y in zip(self.names, self.inputs, self.labels):
            if x.shape[1:] != y.shape:
                raise ValueError(f"{cache}/{n}: input {tuple(x.shape[1:])} and label {tuple(y.shape)} differ in size")
        self.augment = augment

    def __len__(self):
        return len(self.names)

    def __getitem__(self, i):
        x, y = self.inputs[i], self.labels[i]
        # `{}` means the default augmentation; `None` (held-out frames) none.
        if self.augment is not None:
            x, y = augmented(x, y, self.augment)
        return x, y


class FusionFrames(torch.utils.data.Dataset):
    """The fusion stage's frames with the frozen RGB stream's output computed once per frame and per
    horizontal flip (`rgb_cache/<name>.pt`: both as float16), so a step runs only the fusion stream.
    The augmentation is the horizontal flip alone, which stays exact (the RGB output of the flipped
    frame is the cached one); crops and shifts would need the RGB stream at every step."""

    def __init__(self, frames: Frames, cache_dir: str, flip: float):
        self.frames, self.cache_dir, self.flip = frames, cache_dir, flip
        self.names = frames.names

    def __len__(self):
        return len(self.frames)

    def path(self, i: int) -> str:
        return f"{self.cache_dir}/{self.frames.names[i]}.pt"

    def __getitem__(self, i):
        x, y = self.frames.inputs[i], self.frames.labels[i]
        both = torch.load(self.path(i), map_location="cpu", weights_only=True)
        if self.flip > 0 and random.random() < self.flip:
            return x.flip(-1), both[1].float(), y.flip(-1)
        return x, both[0].float(), y


def augmented(x: torch.Tensor, y: torch.Tensor, options: dict):
    """A random horizontal flip, a random crop of at least `min_crop` of each side resized back, and a
    shift of up to `shift` pixels (what it uncovers is zero input and IGNORE label)."""
    _, h, w = x.shape
    if random.random() < options.get("flip", 0.5):
        x, y = x.flip(-1), y.flip(-1)
    min_crop = options.get("min_crop", 0.8)
    if min_crop < 1.0:
        s = random.uniform(min_crop, 1.0)
        ch, cw = max(1, round(h * s)), max(1, round(w * s))
        top, left = random.randint(0, h - ch), random.randint(0, w - cw)
        x = F.interpolate(x[None, :, top : top + ch, left : left + cw], size=(h, w), mode="bilinear", align_corners=False)[0]
        y = F.interpolate(y[None, None, top : top + ch, left : left + cw].float(), size=(h, w), mode="nearest")[0, 0].long()
    shift = options.get("shift", 8)
    if shift > 0:
        dx, dy = random.randint(-shift, shift), random.randint(-shift, shift)
        x = torch.roll(x, (dy, dx), dims=(1, 2))
        y = torch.roll(y, (dy, dx), dims=(0, 1))
        if dy > 0:
            x[:, :dy], y[:dy] = 0, IGNORE
        elif dy < 0:
            x[:, dy:], y[dy:] = 0, IGNORE
        if dx > 0:
            x[:, :, :dx], y[:, :dx] = 0, IGNORE
        elif dx < 0:
            x[:, :, dx:], y[:, dx:] = 0, IGNORE
    return x, y


def write_label(path: str, ids: torch.Tensor) -> None:
    """An H x W id map as an 8-bit grey PNG."""
    Image.fromarray(ids.to(torch.uint8).cpu().numpy(), mode="L").save(path)
