#!/usr/bin/env bash
# Makes (or reuses) the Python virtual environment the trainer runs in (torch, numpy, Pillow,
# pinned in trainer/requirements.txt), outside the clone, keyed by a hash of the requirements, so
# CI reuses it between runs. Prints the venv's python on stdout (nothing when torch could not be
# installed). Users point rgbt-label at any Python with these packages (--python or
# RGBT_LABEL_PYTHON); `rgbt-label train --check` says what is missing.
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
key="$(sha256sum "$here/requirements.txt" | cut -c1-12)"
root="${RGBT_VENV_ROOT:-${XDG_CACHE_HOME:-$HOME/.cache}/rgbt-label}"
venv="$root/torch-$key"
py="$venv/bin/python"
if [ ! -x "$py" ]; then
  mkdir -p "$root"
  python3 -m venv "$venv" >&2 || { echo "cannot create a venv at $venv" >&2; exit 0; }
fi
if ! "$py" -c "import torch, numpy, PIL" 2>/dev/null; then
  echo "installing the trainer's requirements into $venv" >&2
  "$py" -m pip install -q --disable-pip-version-check --no-cache-dir -r "$here/requirements.txt" >&2 \
    || echo "could not install the trainer's requirements" >&2
fi
"$py" -c "import torch, numpy, PIL" 2>/dev/null && echo "$py"
exit 0
