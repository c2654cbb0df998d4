#!/bin/bash
# Issue #35's scale table: `info` and `status` on generated datasets of 1,000 / 10,000 / 100,000
# frames (64x36, five files a frame), warm (hyperfine medians after a warm-up) and peak RSS
# (/usr/bin/time). Datasets are generated once under $DATA (100,000 frames: 500,000 files, 2.2 GB,
# about 8 minutes) and reused. Run by hand after `cargo build --release`; needs hyperfine.
# B=... picks another binary (a baseline build) for a side-by-side run in the same session; COLD=1
# drops the page cache before every run (root: /proc/sys/vm/drop_caches).
set -e
cd "$(dirname "$0")/.."
B=${B:-target/release/rgbt-label}
DATA=${DATA:-/tmp/rgbt-scale}
SIZES=${SIZES:-"1000 10000 100000"}
RUNS=${RUNS:-5}
PREPARE=(); [ "${COLD:-0}" = 1 ] && PREPARE=(--prepare 'sync; echo 3 > /proc/sys/vm/drop_caches')
mkdir -p "$DATA"
for n in $SIZES; do
  ds="$DATA/ds$n"
  [ -d "$ds" ] || "$B" synth "$ds" --frames "$n" --width 64 --height 36 > /dev/null
done
for n in $SIZES; do
  ds="$DATA/ds$n"
  hyperfine --runs "$RUNS" --warmup 1 "${PREPARE[@]}" --style basic --export-json "$DATA/hyperfine-$n.json" \
    -n "info $n" "$B info $ds" -n "status $n" "$B status $ds" 2>&1 | grep -E "^(Benchmark|  Time)"
  for cmd in info status; do
    /usr/bin/time -f "$cmd $n: peak RSS %M KB" "$B" $cmd "$ds" > /dev/null
  done
done
