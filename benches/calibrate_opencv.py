#!/usr/bin/env python3
"""OpenCV's side of the calibration comparison (docs/PERFORMANCE.md), run by hand, never in the tests.

Reads the same capture folder as `rgbt-label calibrate` (rgb/<name>.png, thermal/<name>.png) and does
what a user of OpenCV would: findChessboardCornersSB (EXHAUSTIVE | ACCURACY) in every image, and,
with --classic, findChessboardCorners + cornerSubPix; then calibrateCamera (plumb_bob) for the RGB
camera, fisheye.calibrate (RECOMPUTE_EXTRINSIC | FIX_SKEW) for the thermal camera and registerCameras
(intrinsics fixed) for the pair, where each has at least 3 views. Prints detection counts, RMS errors
and time; with --truth truth.json also how far the thermal camera's focal length is from the truth.

    python3 benches/calibrate_opencv.py DIR --board 9x6 --square 0.05 [--classic] [--json]
    python3 benches/calibrate_opencv.py --rgb RGB_DIR --thermal THERMAL_DIR --board 4x6 --square 0.035 \
        [--rgb-prep plain,clahe] [--thermal-prep plain,background] [--thermal-model fisheye|plumb_bob]

Real captures (issue #33): any .png/.tif/.pgm/.ppm, paired by equal stems or else by the numbers in
their names (a number every file of a folder shares is ignored), as rgbt-label pairs them. Colour is
read as OpenCV users do (cvtColor BGR->GRAY, also for false-colour thermal), 16-bit by a 0.5-99.5 %
stretch. --*-prep lists preprocessings tried in turn until the board is found: plain, clahe
(CLAHE clip 2, 8x8 tiles), background (the image minus a Gaussian blur of sigma 15 px, a 5-95 %
stretch, a 1 px blur and CLAHE: what the VIMS thermal set needs).
"""

import argparse
import json
import pathlib
import sys
import time

import cv2
import numpy as np


def load(path):
    """The image as grey, 8-bit or (thermal) 16-bit as stored; colour by cvtColor as OpenCV users do."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        sys.exit(f"cannot read {path}")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return image


def to8(image):
    """16-bit stretched from its 0.5-99.5 % range to 8 bits; 8-bit as is."""
    if image.dtype == np.uint8:
        return image
    lo, hi = np.percentile(image, [0.5, 99.5])
    return np.clip((image.astype(np.float64) - lo) * 255.0 / max(hi - lo, 1.0), 0, 255).astype(np.uint8)


EXTENSIONS = (".png", ".tif", ".tiff", ".pgm", ".ppm")


def prepare(image, prep):
    if prep == "plain":
        return to8(image)
    if prep == "clahe":
        return cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(to8(image))
    if prep == "background":
        # On the stored values (16-bit keeps the board's few counts under the hot spot).
        f = image.astype(np.float32)
        high = f - cv2.GaussianBlur(f, (0, 0), 15)
        lo, hi = np.percentile(high, [5, 95])
        out = np.clip((high - lo) * 255.0 / max(hi - lo, 1e-6), 0, 255).astype(np.uint8)
        out = cv2.GaussianBlur(out, (0, 0), 1)
        return cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(out)
    sys.exit(f"unknown preprocessing {prep!r} (plain, clahe, background)")


def numbers(stem):
    import re
    return [str(int(g)) for g in re.findall(r"\d+", stem)]


def keys(stems):
    """Each stem's pairing key by numbers, dropping a number every stem shares."""
    groups = [numbers(s) for s in stems]
    same_shape = len(stems) > 1 and len({len(g) for g in groups}) == 1
    constant = [same_shape and all(g[i] == groups[0][i] for g in groups) for i in range(len(groups[0]) if groups else 0)]
    if constant and all(constant):
        constant = [False] * len(constant)
    return ["_".join(v for i, v in enumerate(g) if not (i < len(constant) and constant[i])) for g in groups]


def pairs_of(rgb_dir, thermal_dir):
    list_of = lambda d: sorted(p for p in pathlib.Path(d).iterdir() if p.suffix.lower() in EXTENSIONS)
    rgb, thermal = list_of(rgb_dir), list_of(thermal_dir)
    if {p.stem for p in rgb} & {p.stem for p in thermal}:
        t = {p.stem: p for p in thermal}
        return [(p.stem, p, t[p.stem]) for p in rgb if p.stem in t]
    t = dict(zip(keys([p.stem for p in thermal]), thermal))
    return [(p.stem, p, t[k]) for p, k in zip(rgb, keys([p.stem for p in rgb])) if k in t]


def find(image, size, classic):
    if classic:
        ok, corners = cv2.findChessboardCorners(image, size, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if ok:
            corners = cv2.cornerSubPix(image, corners, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        return ok, corners
    return cv2.findChessboardCornersSB(image, size, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("dir", nargs="?")
    parser.add_argument("--rgb", help="the RGB camera's folder (with --thermal, instead of DIR)")
    parser.add_argument("--thermal", help="the thermal camera's folder")
    parser.add_argument("--rgb-prep", default="plain")
    parser.add_argument("--thermal-prep", default="plain")
    parser.add_argument("--thermal-model", default="fisheye", choices=["fisheye", "plumb_bob"])
    parser.add_argument("--board", required=True)
    parser.add_argument("--square", type=float, required=True)
    parser.add_argument("--classic", action="store_true")
    parser.add_argument("--truth")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", help="write OpenCV's result as an rgbt-label calibration file (for calib-diff)")
    args = parser.parse_args()
    cols, rows = (int(v) for v in args.board.lower().split("x"))
    size = (cols, rows)
    obj = np.zeros((cols * rows, 1, 3), np.float64)
    obj[:, 0, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * args.square
    if args.rgb and args.thermal:
        listed = pairs_of(args.rgb, args.thermal)
    else:
        root = pathlib.Path(args.dir)
        listed = pairs_of(root / "rgb", root / "thermal")
    names = [name for name, _, _ in listed]
    preps = {"rgb": args.rgb_prep.split(","), "thermal": args.thermal_prep.split(",")}
    started = time.perf_counter()
    found = {"rgb": {}, "thermal": {}}
    shapes = {}
    for name, rgb_path, thermal_path in listed:
        for camera, path in (("rgb", rgb_path), ("thermal", thermal_path)):
            image = load(path)
            shapes[camera] = image.shape[::-1]
            for prep in preps[camera]:
                ok, corners = find(prepare(image, prep), size, args.classic)
                if ok:
                    found[camera][name] = corners.reshape(-1, 1, 2).astype(np.float64)
                    break
    detected = time.perf_counter() - started
    result = {
        "views": len(names),
        "rgb_detected": len(found["rgb"]),
        "thermal_detected": len(found["thermal"]),
        "detector": "findChessboardCorners+cornerSubPix" if args.classic else "findChessboardCornersSB",
    }
    if len(found["rgb"]) >= 3:
        views = list(found["rgb"].values())
        rms, k1, d1, _, _ = cv2.calibrateCamera([obj.astype(np.float32)] * len(views), [v.astype(np.float32) for v in views], shapes["rgb"], None, None)
        result["rms_rgb_px"] = rms
    if len(found["thermal"]) >= 3:
        views = list(found["thermal"].values())
        flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
        try:
            if args.thermal_model == "plumb_bob":
                rms, k2, d2, _, _ = cv2.calibrateCamera([obj.astype(np.float32)] * len(views), [v.astype(np.float32) for v in views], shapes["thermal"], None, None)
            else:
                rms, k2, d2, _, _ = cv2.fisheye.calibrate([obj] * len(views), views, shapes["thermal"], None, None, flags=flags)
            result["rms_thermal_px"] = rms
            if args.truth:
                truth = json.loads(pathlib.Path(args.truth).read_text())
                result["thermal_fx_error_px"] = abs(k2[0, 0] - truth["thermal"]["K"][0][0])
        except cv2.error as e:
            result["thermal_error"] = str(e).strip().splitlines()[-1]
    both = [n for n in names if n in found["rgb"] and n in found["thermal"]]
    if len(both) >= 3 and "rms_rgb_px" in result and "rms_thermal_px" in result:
        try:
            if hasattr(cv2, "registerCameras"):
                out = cv2.registerCameras(
                    [obj] * len(both), [obj] * len(both),
                    [found["rgb"][n] for n in both], [found["thermal"][n] for n in both],
                    k1, d1, cv2.CALIB_MODEL_PINHOLE, k2, d2,
                    cv2.CALIB_MODEL_PINHOLE if args.thermal_model == "plumb_bob" else cv2.CALIB_MODEL_FISHEYE, None, None)
            elif args.thermal_model == "plumb_bob":
                # OpenCV 4: stereoCalibrate pairs two pinhole cameras (intrinsics fixed, as above).
                ret = cv2.stereoCalibrate(
                    [obj.astype(np.float32)] * len(both),
                    [found["rgb"][n].astype(np.float32) for n in both], [found["thermal"][n].astype(np.float32) for n in both],
                    k1, d1, k2, d2, shapes["rgb"], flags=cv2.CALIB_FIX_INTRINSIC)
                out = (ret[0], ret[5], ret[6])
            else:
                raise cv2.error("this OpenCV has no registerCameras for a pinhole + fisheye pair (OpenCV 5 has; or --thermal-model plumb_bob)")
            result["rms_stereo_px"] = out[0]
            if args.out:
                camera = lambda k, d, size, model: {"K": k.tolist(), "distortion_model": model, "D": d.ravel().tolist(), "size": list(size)}
                calib = {
                    "rgb": camera(k1, d1, shapes["rgb"], "plumb_bob"),
                    "thermal": camera(k2, d2, shapes["thermal"], args.thermal_model),
                    "thermal_from_rgb": {"R": out[1].tolist(), "t": out[2].ravel().tolist()},
                    "depth_scale": 2560,
                    "pixel_convention": "opencv",
                }
                pathlib.Path(args.out).write_text(json.dumps(calib, indent=1))
        except cv2.error as e:
            result["stereo_error"] = str(e).strip().splitlines()[-1]
    result["seconds"] = time.perf_counter() - started
    result["detection_seconds"] = detected
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")


if __name__ == "__main__":
    main()
