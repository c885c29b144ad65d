# Sourced by every script in scripts/: makes sure .venv exists with the pinned dependencies
# and the package installed, then puts it first on PATH. Quick when nothing changed.
set -euo pipefail
ZMP_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ZMP_VENV="${ZMP_VENV:-$ZMP_ROOT/.venv}"
_zmp_python="${ZMP_PYTHON:-python3.11}"
command -v "$_zmp_python" >/dev/null 2>&1 || _zmp_python=python3
_zmp_stamp_want="$(cat "$ZMP_ROOT/requirements.txt" "$ZMP_ROOT/constraints.txt" "$ZMP_ROOT/setup.py" | sha256sum | cut -c1-16)"
if [ ! -x "$ZMP_VENV/bin/python" ] || [ "$(cat "$ZMP_VENV/.zmp_stamp" 2>/dev/null)" != "$_zmp_stamp_want" ]; then
  if ! "$_zmp_python" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)'; then
    echo "zmp_mm_control needs Python 3.11 (pybullet 3.2.7 ships a cp311 wheel); found: $("$_zmp_python" --version 2>&1)" >&2
    exit 1
  fi
  echo "[bootstrap] creating $ZMP_VENV with pinned dependencies (first run, under a minute)..." >&2
  [ -x "$ZMP_VENV/bin/python" ] || "$_zmp_python" -m venv "$ZMP_VENV"
  "$ZMP_VENV/bin/python" -m pip install -q --disable-pip-version-check \
      -r "$ZMP_ROOT/requirements.txt" -c "$ZMP_ROOT/constraints.txt"
  "$ZMP_VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e "$ZMP_ROOT"
  echo "$_zmp_stamp_want" > "$ZMP_VENV/.zmp_stamp"
  echo "[bootstrap] done" >&2
fi
export PATH="$ZMP_VENV/bin:$ZMP_VENV/lib/zmp_mm_control:$PATH"   # and the nodes (plant ...)
# The PyPI ROS wheels keep their ament index under the venv's share/; point ament at it.
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$ZMP_VENV"
# Default to localhost-only discovery (see README, "Security").
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _zmp_python _zmp_stamp_want
