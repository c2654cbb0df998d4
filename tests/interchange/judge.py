"""The other side's own code judges rgbt-label's interchange files (tests/suite/interchange.rs runs this
in the venv that tests/interchange/venv.sh makes). Each command either reads our files with the
real library and writes what it sees as class-id PNGs, or writes files with the real library (and
the class-id PNGs it means) for our importer to read. Any disagreement inside a command (an
area, a box, an RLE string) exits non-zero with the reason."""

import glob
import logging
import json
import os
import random
import sys

import numpy as np
from PIL import Image


def fail(msg):
    print(msg, file=sys.stderr)
    sys.exit(1)


def save_ids(path, arr):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    Image.fromarray(arr.astype(np.uint8), mode="L").save(path)


def frames_of(ds):
    """(split, name, width, height) of every frame of a PST900 dataset folder."""
    out = []
    for p in sorted(glob.glob(os.path.join(ds, "*", "rgb", "*.png"))):
        split = p.split(os.sep)[-3]
        w, h = Image.open(p).size
        out.append((split, os.path.splitext(os.path.basename(p))[0], w, h))
    return out


def judge_coco(json_path, out_dir):
    """pycocotools decodes our annotations; area and bbox must equal its own."""
    from pycocotools import mask as mu
    from pycocotools.coco import COCO

    coco = COCO(json_path)
    for img_id, img in coco.imgs.items():
        h, w = img["height"], img["width"]
        sem = np.zeros((h, w), np.uint8)
        for ann in coco.loadAnns(coco.getAnnIds(imgIds=[img_id])):
            rle = coco.annToRLE(ann)
            m = mu.decode(rle)
            area = int(mu.area(rle))
            if area != ann["area"]:
                fail(f"{img['file_name']} ann {ann['id']}: area {ann['area']} but pycocotools says {area}")
            bbox = [float(v) for v in mu.toBbox(rle)]
            if bbox != [float(v) for v in ann["bbox"]]:
                fail(f"{img['file_name']} ann {ann['id']}: bbox {ann['bbox']} but pycocotools says {bbox}")
            if isinstance(ann["segmentation"], dict):
                again = mu.encode(np.asfortranarray(m))["counts"].decode("ascii")
                if again != ann["segmentation"]["counts"]:
                    fail(f"{img['file_name']} ann {ann['id']}: our RLE string differs from pycocotools.encode")
            elif ann["iscrowd"] != 0:
                fail(f"ann {ann['id']}: polygons with iscrowd {ann['iscrowd']}")
            sem[m.astype(bool)] = ann["category_id"]
        save_ids(os.path.join(out_dir, os.path.splitext(img["file_name"])[0] + ".png"), sem)


def judge_labelme(src, out_dir):
    """labelme's LabelFile loads our files and its shapes_to_label gives the masks."""
    from labelme._label_file import LabelFile
    from labelme.utils.shape import shapes_to_label

    for path in sorted(glob.glob(os.path.join(src, "*", "*.json"))):
        lf = LabelFile(path)
        raw = json.load(open(path))
        ids = raw["rgbt"]["class_ids"]
        img = np.asarray(Image.open(os.path.join(os.path.dirname(path), lf.imagePath)))
        cls, _ = shapes_to_label(img.shape, lf.shapes, ids)
        if lf.otherData.get("rgbt", {}).get("frame") != raw["rgbt"]["frame"]:
            fail(f"{path}: labelme dropped the rgbt key")
        save_ids(os.path.join(out_dir, os.path.splitext(os.path.basename(path))[0] + ".png"), cls)


def real_labelme(src, out_dir, map_json):
    """labelme files as labelme wrote them (another folder, Windows separators): labelme's own
    shapes_to_label, class names through the map the import is given. (LabelFile is not used: on
    Linux it cannot open an imagePath with Windows separators, which is the case judged.)"""
    from labelme.utils.shape import shapes_to_label

    to_id = json.load(open(map_json))
    for path in sorted(glob.glob(os.path.join(src, "**", "*.json"), recursive=True)):
        raw = json.load(open(path))
        h, w = raw["imageHeight"], raw["imageWidth"]
        # A mask shape's mask is a base64 PNG in the file; labelme's LabelFile decodes it so.
        from labelme import utils

        shapes = [
            dict(label=s["label"], points=s["points"], shape_type=s.get("shape_type") or "polygon",
                 group_id=s.get("group_id"), flags=s.get("flags", {}),
                 mask=utils.img_b64_to_arr(s["mask"]).astype(bool) if s.get("mask") else None)
            for s in raw["shapes"]
        ]
        cls, _ = shapes_to_label((h, w), shapes, to_id)
        save_ids(os.path.join(out_dir, os.path.splitext(os.path.basename(path))[0] + ".png"), cls)


def real_coco(json_path, out_dir, map_json):
    """A COCO instances file as pycocotools decodes it: annToMask of each annotation in file order
    (the later wins), category names through the map the import is given; images whose annotations
    have no segmentation are left out (the import skips them)."""
    from pycocotools.coco import COCO

    to_id = json.load(open(map_json))
    coco = COCO(json_path)
    names = {c["id"]: c["name"] for c in coco.dataset["categories"]}
    for image in coco.dataset["images"]:
        anns = [a for a in coco.dataset["annotations"] if a["image_id"] == image["id"]]
        drawn = [a for a in anns if a.get("segmentation")]
        if anns and not drawn:
            continue
        ids = np.zeros((image["height"], image["width"]), np.uint8)
        for a in drawn:
            ids[coco.annToMask(a) > 0] = to_id[names[a["category_id"]]]
        save_ids(os.path.join(out_dir, os.path.splitext(os.path.basename(image["file_name"]))[0] + ".png"), ids)


def masks_to_ids(item, names_to_id, label_names):
    img = item.media.data if hasattr(item.media, "data") else None
    h, w = (img.shape[0], img.shape[1]) if img is not None else item.media.size
    sem = np.zeros((h, w), np.uint8)
    for ann in sorted(item.annotations, key=lambda a: getattr(a, "z_order", 0)):
        if ann.type.name != "mask":
            continue
        sem[ann.image.astype(bool)] = names_to_id[label_names[ann.label]]
    return sem


def judge_datumaro(src, fmt, out_dir, names, reexport=None):
    """Datumaro imports our folder (format `fmt`) and, optionally, exports it again as VOC
    segmentation masks and as Datumaro JSON for our importer to read back."""
    import datumaro as dm

    ds = dm.Dataset.import_from(src, fmt)
    cats = ds.categories()[dm.AnnotationType.label]
    label_names = [l.name for l in cats.items]
    names_to_id = {n: i for i, n in enumerate(names)}
    for n in label_names:
        if n not in names_to_id:
            fail(f"datumaro read label {n!r}, which is not one of ours: {names}")
    count = 0
    for item in ds:
        sem = masks_to_ids(item, names_to_id, label_names)
        save_ids(os.path.join(out_dir, os.path.basename(item.id) + ".png"), sem)
        count += 1
    if count == 0:
        fail(f"datumaro found no items in {src}")
    if reexport:
        ds.export(os.path.join(reexport, "voc"), "voc_segmentation", save_media=True, apply_colormap=True)
        ds.export(os.path.join(reexport, "datumaro"), "datumaro", save_media=False)


def make_coco(ds_dir, out_json, expected_dir, names, seed):
    """A COCO file written with pycocotools: random polygons (fractional, partly outside the image,
    overlapping) and masks as compressed and uncompressed RLE; the expected ids follow file order."""
    from pycocotools import mask as mu

    rnd = random.Random(seed)
    images, anns, cats = [], [], [{"id": i, "name": n} for i, n in enumerate(names) if i > 0]
    for n, (split, name, w, h) in enumerate(frames_of(ds_dir)):
        images.append({"id": n + 1, "file_name": f"{name}.png", "width": w, "height": h})
        sem = np.zeros((h, w), np.uint8)
        for k in range(6):
            cat = rnd.randrange(1, len(names))
            kind = k % 3
            if kind == 0:
                cx, cy, r = rnd.uniform(-5, w + 5), rnd.uniform(-5, h + 5), rnd.uniform(3, min(w, h) / 3)
                pts = []
                for j in range(rnd.randrange(3, 9)):
                    a = 6.283185307 * j / 8 + rnd.uniform(0, 0.5)
                    rr = r * rnd.uniform(0.4, 1.0)
                    pts += [round(cx + rr * np.cos(a), 2), round(cy + rr * np.sin(a), 2)]
                seg = [pts]
                rle = mu.merge(mu.frPyObjects(seg, h, w))
            else:
                m = np.zeros((h, w), np.uint8, order="F")
                x0, y0 = rnd.randrange(0, w - 2), rnd.randrange(0, h - 2)
                m[y0 : y0 + rnd.randrange(1, h // 2), x0 : x0 + rnd.randrange(1, w // 2)] = 1
                m[rnd.randrange(0, h), :] = 0
                rle = mu.encode(np.asfortranarray(m))
                if kind == 1:
                    seg = {"size": rle["size"], "counts": rle["counts"].decode("ascii")}
                else:
                    # Uncompressed RLE, as Datumaro's COCO export writes it.
                    flat = m.flatten(order="F")
                    counts, cur, run = [], 0, 0
                    for v in flat:
                        if v != cur:
                            counts.append(run)
                            cur, run = v, 0
                        run += 1
                    counts.append(run)
                    seg = {"size": [h, w], "counts": counts}
            sem[mu.decode(rle).astype(bool)] = cat
            anns.append({"id": len(anns) + 1, "image_id": n + 1, "category_id": cat, "segmentation": seg,
                         "area": float(mu.area(rle)), "bbox": list(mu.toBbox(rle)), "iscrowd": int(kind != 0)})
        save_ids(os.path.join(expected_dir, name + ".png"), sem)
    json.dump({"images": images, "annotations": anns, "categories": cats}, open(out_json, "w"))


def make_labelme(ds_dir, out_dir, expected_dir, names, seed):
    """labelme files written by labelme's LabelFile with every shape type at fractional positions,
    and the ids its shapes_to_label gives."""
    from labelme import utils
    from labelme._label_file import LabelFile
    from labelme.utils.shape import shapes_to_label

    rnd = random.Random(seed)
    to_id = {n: i for i, n in enumerate(names)}
    for split, name, w, h in frames_of(ds_dir):
        shapes = []
        kinds = ["polygon", "rectangle", "circle", "line", "linestrip", "point", "mask", "polygon", "circle"]
        for k, kind in enumerate(kinds):
            label = names[rnd.randrange(1, len(names))]
            p = lambda: [rnd.uniform(-3, w + 3), rnd.uniform(-3, h + 3)]
            mask = None
            if kind == "polygon":
                pts = [p() for _ in range(rnd.randrange(3, 8))]
            elif kind == "rectangle" or kind == "line":
                pts = [p(), p()]
            elif kind == "circle":
                c = p()
                pts = [c, [c[0] + rnd.uniform(-30, 30), c[1] + rnd.uniform(-30, 30)]]
            elif kind == "linestrip":
                pts = [p() for _ in range(4)]
            elif kind == "point":
                pts = [p()]
            else:
                x1, y1 = rnd.randrange(0, w - 10), rnd.randrange(0, h - 10)
                x2, y2 = min(w - 1, x1 + rnd.randrange(1, 40)), min(h - 1, y1 + rnd.randrange(1, 40))
                mask = np.array([[rnd.random() < 0.6 for _ in range(x2 - x1 + 1)] for _ in range(y2 - y1 + 1)])
                pts = [[float(x1), float(y1)], [float(x2), float(y2)]]
            shapes.append({"label": label, "points": pts, "group_id": None, "description": "", "shape_type": kind,
                           "flags": {}, "mask": None if mask is None else utils.img_arr_to_b64(mask.astype(np.uint8))})
        path = os.path.join(out_dir, f"{name}.json")
        os.makedirs(out_dir, exist_ok=True)
        Image.open(os.path.join(ds_dir, split, "rgb", name + ".png")).save(os.path.join(out_dir, name + ".png"))
        LabelFile().save(path, shapes, f"{name}.png", h, w)
        # What labelme itself makes of the file it wrote.
        lf = LabelFile(path)
        cls, _ = shapes_to_label((h, w), lf.shapes, to_id)
        save_ids(os.path.join(expected_dir, name + ".png"), cls)


def make_datumaro(ds_dir, out_dir, names):
    """Our label PNGs as a Datumaro dataset written by Datumaro itself (one mask per class)."""
    import datumaro as dm

    items = []
    for split, name, w, h in frames_of(ds_dir):
        lab = np.asarray(Image.open(os.path.join(ds_dir, split, "labels", name + ".png")))
        anns = [dm.Mask(image=(lab == c), label=int(c), z_order=0) for c in np.unique(lab) if c != 0]
        items.append(dm.DatasetItem(id=name, subset=split, annotations=anns, media=dm.Image.from_numpy(np.zeros((h, w, 3), np.uint8))))
    ds = dm.Dataset.from_iterable(items, categories=list(names))
    ds.export(out_dir, "datumaro", save_media=False)


def main():
    logging.disable(logging.WARNING)
    try:
        from loguru import logger

        logger.remove()
    except ImportError:
        pass
    cmd, args = sys.argv[1], sys.argv[2:]
    names = json.loads(os.environ.get("RGBT_CLASSES", '["background","fire extinguisher","backpack","hand drill","survivor"]'))
    if cmd == "judge-coco":
        judge_coco(*args)
    elif cmd == "judge-labelme":
        judge_labelme(*args)
    elif cmd == "real-labelme":
        real_labelme(*args)
    elif cmd == "real-coco":
        real_coco(*args)
    elif cmd == "judge-datumaro":
        src, fmt, out = args[:3]
        judge_datumaro(src, fmt, out, names, args[3] if len(args) > 3 else None)
    elif cmd == "make-coco":
        make_coco(args[0], args[1], args[2], names, int(args[3]))
    elif cmd == "make-labelme":
        make_labelme(args[0], args[1], args[2], names, int(args[3]))
    elif cmd == "make-datumaro":
        make_datumaro(args[0], args[1], names)
    else:
        fail(f"unknown command {cmd}")


if __name__ == "__main__":
    main()
