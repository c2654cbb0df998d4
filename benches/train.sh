#!/bin/bash
# docs/PERFORMANCE.md's training table: seconds per epoch of `rgbt-label train` beside a plain PyTorch
# loop over the same prepared run folder (benches/train_plain_loop.py), for MFNet at its own size
# (480x640) and PSTNet's fusion stage at 640x360 (RGB stream frozen and cached). Whole commands with
# hyperfine (1 warm-up, RUNS runs, medians), each doing EPOCHS epochs after the same start-up (Python,
# torch, reading the cache), so the difference is rgbt-label's orchestration: its events, scoring each
# epoch with its own evaluation, keeping model_best.pth. Run by hand after `cargo build --release` (or
# BIN=target/debug/rgbt-label: the orchestration is PNG decoding and counting, built at opt-level 2), with
# PY set to the trainer's venv python (PY=$(bash trainer/venv.sh)); writes under ${WORK:-/tmp/trainbench}.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${BIN:-$PWD/target/release/rgbt-label}
W=${WORK:-/tmp/trainbench}
RUNS=${RUNS:-3}
EPOCHS=${EPOCHS:-2}
FRAMES=${FRAMES:-8}
PY=${PY:?set PY to the trainer venv python}
mkdir -p "$W"
for case in "mfnet 640 480" "pstnet 640 360"; do
  set -- $case
  arch=$1 w=$2 h=$3
  ds=$W/ds-$arch run=$W/run-$arch
  if [ ! -d "$ds" ]; then
    $B synth "$ds" --frames "$FRAMES" --width "$w" --height "$h" --seed 5 >/dev/null
    for label in "$ds"/*/labels/*.png; do
      $B workflow "$ds" "$(basename "$label" .png)" verify --user bench >/dev/null
    done
  fi
  # The run folder once (inputs cached); each timed run starts it over from epoch 0 on that cache.
  $B train "$ds" --arch "$arch" --out "$run" --epochs 1 --batch 2 --python "$PY" >/dev/null 2>&1
  reset="rm -rf $run/state.pt $run/metrics.jsonl $run/val $run/epochs $run/model_best.pth $W/plain-$arch"
  hyperfine -N --warmup 1 --runs "$RUNS" --prepare "$reset" --export-json "$W/$arch.json" \
    -n rgbt-label "$B train $ds --arch $arch --out $run --epochs $EPOCHS --batch 2 --python $PY" \
    -n plain "env PYTHONPATH=$run/trainer $PY benches/train_plain_loop.py $run $EPOCHS $W/plain-$arch" >/dev/null
  python3 - "$W/$arch.json" "$arch" "$EPOCHS" <<'PYEOF'
import json, sys
r = {x["command"]: x["median"] for x in json.load(open(sys.argv[1]))["results"]}
a, b, n = r["rgbt-label"], r["plain"], int(sys.argv[3])
print(f"{sys.argv[2]:<7} rgbt-label {a:7.2f} s  plain loop {b:7.2f} s  ({n} epochs)  ratio {a / b:.3f}")
PYEOF
done
