#!/bin/bash
# docs/PERFORMANCE.md's calibration table: detection and landing error against the thermal contrast,
# ours and OpenCV's findChessboardCornersSB on the same files. Run by hand after `cargo build --release`
# (needs python3 with opencv-python-headless); writes under /tmp/sweep.
set -e
cd "$(dirname "$0")/.."
B=target/release/rgbt-label
for c in 10 15 20 30 45 60; do
  d=/tmp/sweep/c$c; rm -rf $d
  $B synth-calibration $d --views 18 --thermal-contrast $c --seed 5 2>/dev/null
  ours=$($B calibrate $d --board 9x6 --square 0.05 --out $d/ours.json --json 2>/dev/null | python3 -c "import json,sys; r=json.load(sys.stdin); print(r['thermal_detected'], r['rgb_detected'], round(r['rms_thermal_px'],3))" || echo "fail")
  cv=$(python3 benches/calibrate_opencv.py $d --board 9x6 --square 0.05 --json --out $d/cv.json | python3 -c "import json,sys; r=json.load(sys.stdin); print(r['thermal_detected'], r['rgb_detected'], round(r.get('rms_thermal_px', float('nan')),3))")
  dours=$($B calib-diff $d/truth.json $d/ours.json --json 2>/dev/null | python3 -c "import json,sys; r=json.load(sys.stdin); print(round(r['rms_px'],3), round(r['p99_px'],3))" || echo "-")
  dcv=$( [ -f $d/cv.json ] && $B calib-diff $d/truth.json $d/cv.json --json 2>/dev/null | python3 -c "import json,sys; r=json.load(sys.stdin); print(round(r['rms_px'],3), round(r['p99_px'],3))" || echo "-")
  echo "contrast $c | ours thermal/rgb/rms: $ours | landing $dours | opencv SB thermal/rgb/rms: $cv | landing $dcv"
done
