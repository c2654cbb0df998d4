#!/bin/bash
# docs/PERFORMANCE.md's interchange table: export and import of 1,000 1280x720 frames in every
# format (hyperfine, whole commands, labels only: --no-images), and pycocotools' encode / decode of
# the same objects in the same run (benches/interchange_pycocotools.py). Run by hand after
# `cargo build --release`, with PY set to the interchange venv's python
# (PY=$(bash tests/interchange/venv.sh)); writes under ${WORK:-/tmp/ixbench}.
set -euo pipefail
cd "$(dirname "$0")/.."
B=$PWD/target/release/rgbt-label
W=${WORK:-/tmp/ixbench}
N=${FRAMES:-1000}
RUNS=${RUNS:-3}
PY=${PY:?set PY to the interchange venv python}
mkdir -p "$W"
if [ ! -d "$W/ds" ]; then
  $B synth "$W/ds" --frames "$N" --width 1280 --height 720 --seed 21 >/dev/null
fi
# The import target: the same frames (RGB hard-linked) without labels; emptied before each run.
if [ ! -d "$W/target" ]; then
  mkdir -p "$W/target"
  for s in train test; do mkdir -p "$W/target/$s"; cp -al "$W/ds/$s/rgb" "$W/target/$s/rgb"; done
fi
clean="rm -rf $W/target/*/labels $W/target/*/labels_orig $W/target/*/review"
for spec in cvat-mask coco coco:--coco-rle labelme datumaro; do
  f=${spec%%:*}; extra=""; tag=$f
  if [ "$spec" != "$f" ]; then extra=${spec#*:}; tag=$f-rle; fi
  out="$W/out-$tag"
  hyperfine -N --warmup 1 --runs "$RUNS" --prepare "rm -rf $out" --export-json "$W/export-$tag.json" \
    "$B export $W/ds $out --format $f --only all --no-images $extra" >/dev/null
  rm -rf "$out"; $B export "$W/ds" "$out" --format "$f" --only all --no-images $extra >/dev/null
  hyperfine -N --warmup 1 --runs "$RUNS" --prepare "$clean" --export-json "$W/import-$tag.json" \
    "$B import $out $W/target --format $f --user bench" >/dev/null
  python3 - "$W/export-$tag.json" "$W/import-$tag.json" "$tag" <<'PYEOF'
import json, sys
e = json.load(open(sys.argv[1]))["results"][0]["median"]
i = json.load(open(sys.argv[2]))["results"][0]["median"]
print(f"{sys.argv[3]:<10} export {e:7.2f} s   import {i:7.2f} s")
PYEOF
done
# With the images (PST900 PNGs copied beside the labels).
hyperfine -N --warmup 1 --runs "$RUNS" --prepare "rm -rf $W/out-img" --export-json "$W/export-img.json" \
  "$B export $W/ds $W/out-img --format coco --only all" >/dev/null
python3 -c "import json; print('coco+images export %.2f s' % json.load(open('$W/export-img.json'))['results'][0]['median'])"
# pycocotools on the very objects our COCO RLE export holds.
"$PY" benches/interchange_pycocotools.py "$W/out-coco-rle" "$W/ds" --runs "$RUNS"
