"""Reading the initial weights rgbt-label hands over (safetensors: no pickle is ever loaded) and
writing checkpoints atomically with the authors' key names."""

import json
import os
import struct

import numpy as np
import torch

_DTYPES = {"F32": np.float32, "F16": np.float16, "BF16": None, "F64": np.float64, "I64": np.int64, "I32": np.int32}


def read_safetensors(path: str) -> dict:
    """A safetensors file as a dict of CPU tensors (the format: an 8-byte little-endian header length,
    a JSON header of dtype / shape / byte offsets, then the raw data)."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 8:
        raise ValueError(f"{path}: too short for a safetensors file")
    (n,) = struct.unpack("<Q", data[:8])
    if 8 + n > len(data):
        raise ValueError(f"{path}: header of {n} bytes runs past the end of the file")
    header = json.loads(data[8 : 8 + n])
    body = data[8 + n :]
    out = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        dtype = _DTYPES.get(entry["dtype"])
        if dtype is None:
            raise ValueError(f"{path}: tensor {name} has unsupported dtype {entry['dtype']}")
        start, end = entry["data_offsets"]
        if not 0 <= start <= end <= len(body):
            raise ValueError(f"{path}: tensor {name} lies outside the file")
        array = np.frombuffer(body[start:end], dtype=dtype).reshape(entry["shape"])
        out[name] = torch.from_numpy(array.copy())
    return out


def authors_keys(arch: str, state: dict) -> dict:
    """The state dict under the authors' names: PSTNet's files were saved from DataParallel
    (`module.`, the fusion model's RGB stream under `rgb_net.module.`); MFNet's has no prefix."""
    if arch == "mfnet":
        return dict(state)
    out = {}
    for k, v in state.items():
        out["module." + k.replace("rgb_net.", "rgb_net.module.", 1)] = v
    return out


def save_atomic(obj, path: str) -> None:
    """torch.save to a temporary file beside `path`, flushed, then renamed over it: a reader (or a
    crash) never sees half a file."""
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
