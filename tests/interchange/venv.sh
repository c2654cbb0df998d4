#!/usr/bin/env bash
# Makes (or reuses) the Python virtual environment in which the interchange tests let the other
# side's own code judge our files: pycocotools, labelme and datumaro, pinned in requirements.txt.
# The venv lives outside the clone, keyed by a hash of the requirements, so CI reuses it between
# runs; each package is installed on its own so that one failing install leaves the others usable.
# Prints the venv's python on stdout (nothing when even pycocotools could not be installed).
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
key="$(sha256sum "$here/requirements.txt" | cut -c1-12)"
root="${RGBT_VENV_ROOT:-${XDG_CACHE_HOME:-$HOME/.cache}/rgbt-label}"
venv="$root/venv-$key"
py="$venv/bin/python"
if [ ! -x "$py" ]; then
  mkdir -p "$root"
  python3 -m venv "$venv" >&2 || { echo "cannot create a venv at $venv" >&2; exit 0; }
fi
while read -r req; do
  [ -z "$req" ] && continue
  module="${req%%==*}"
  if ! "$py" -c "import $module" 2>/dev/null; then
    echo "installing $req into $venv" >&2
    "$py" -m pip install -q --disable-pip-version-check "$req" >&2 || echo "could not install $req" >&2
  fi
done < "$here/requirements.txt"
"$py" -c "import pycocotools" 2>/dev/null && echo "$py"
exit 0
