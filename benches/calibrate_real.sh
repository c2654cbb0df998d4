#!/bin/bash
# docs/PERFORMANCE.md's real-rig table (issue #33): `rgbt-label calibrate` and OpenCV
# (benches/calibrate_opencv.py with the preprocessing each set needs) on the real captures in
# ../shared/realcalib, read from there: boards found, RMS and seconds (hyperfine medians).
# Run by hand after `cargo build --release`; needs hyperfine and a python3 with opencv-python-headless
# (PY=...; the interchange venv has it).
set -e
cd "$(dirname "$0")/.."
B=${B:-target/release/rgbt-label}
PY=${PY:-python3}
R=../shared/realcalib
OUT=${OUT:-/tmp/calibrate_real}; mkdir -p "$OUT"
ZED="$R/zed2i-lepton35"
VIMS_RGB="$R/vims-rgbt-rig/test_imgs/13020556_resized"; VIMS_T="$R/vims-rgbt-rig/test_imgs/5003"
ours_zed="$B calibrate $ZED --board 4x6 --square 0.035 --out $OUT/zed.json --json"
ours_vims="$B calibrate --rgb $VIMS_RGB --thermal $VIMS_T --board 9x6 --square 0.0231 --out $OUT/vims.json --json"
cv_zed="$PY benches/calibrate_opencv.py --rgb $ZED/zed_images --thermal $ZED/thermal_images --board 4x6 --square 0.035 --rgb-prep plain,clahe --thermal-prep plain,clahe --json"
cv_vims="$PY benches/calibrate_opencv.py --rgb $VIMS_RGB --thermal $VIMS_T --board 9x6 --square 0.0231 --thermal-prep plain,background --json"
summary() {
  $PY -c "import json,sys; r=json.load(sys.stdin); print('RGB', r.get('rgb_detected'), 'thermal', r.get('thermal_detected'), 'used', r.get('used', '-'), 'rms rgb', round(r.get('rms_rgb_px', float('nan')), 3), 'thermal', round(r.get('rms_thermal_px', float('nan')), 3), 'pair', round(r.get('rms_stereo_px', float('nan')), 3), 'rgb alone', round(r.get('rms_rgb_alone_px', float('nan')), 3), 'thermal alone', round(r.get('rms_thermal_alone_px', float('nan')), 3))"
}
# Each camera alone is comparable as it is; the pair needs one model both can pair (OpenCV 4's
# stereoCalibrate pairs two pinhole cameras; registerCameras, for pinhole + fisheye, is OpenCV 5's).
for set in zed vims; do
  o=ours_$set; c=cv_$set
  echo "$set ours (thermal fisheye):      $(${!o} 2>/dev/null | summary)"
  echo "$set opencv (thermal fisheye):    $(${!c} 2>/dev/null | summary)"
  echo "$set ours (thermal plumb_bob):    $(${!o} --thermal-model plumb_bob 2>/dev/null | summary)"
  echo "$set opencv (thermal plumb_bob):  $(${!c} --thermal-model plumb_bob 2>/dev/null | summary)"
done
hyperfine --runs ${RUNS:-3} --warmup 1 --export-json "$OUT/hyperfine.json" \
  -n "ours zed" "$ours_zed" -n "opencv zed" "$cv_zed" -n "ours vims" "$ours_vims" -n "opencv vims" "$cv_vims"
