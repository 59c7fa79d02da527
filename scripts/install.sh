#!/usr/bin/env bash
# Install brrt into .venv with pinned versions (requirements/lock.txt). Idempotent: with nothing changed a
# second run only checks the stamp and returns in seconds. Called by `make install`.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
VENV=.venv
STAMP=$VENV/.brrt-installed

# System library open3d needs (Debian: libusb-1.0-0). ldconfig's list is read whole first: piped into `grep -q`
# under pipefail, ldconfig dies of SIGPIPE when grep stops early and the library would look missing (1 in 7 here).
ldcache=$(ldconfig -p 2>/dev/null || true)
if ! grep -q 'libusb-1.0.so.0' <<<"$ldcache"; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "install: libusb-1.0-0 missing (open3d needs it); installing it with apt-get" >&2
    # another apt-get (say a CI clone's install) may hold apt's locks: try again for up to 5 min, not fail at once
    for try in $(seq 60); do
      if (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0) >/dev/null 2>/tmp/brrt-apt.$$; then
        break
      fi
      if ! grep -q 'Could not get lock' /tmp/brrt-apt.$$ || [ "$try" = 60 ]; then
        cat /tmp/brrt-apt.$$ >&2; rm -f /tmp/brrt-apt.$$
        echo "install: apt-get could not install libusb-1.0-0 (open3d needs it)" >&2
        exit 1
      fi
      echo "install: apt is busy (another install holds its lock); trying again in 5 s" >&2
      sleep 5
    done
    rm -f /tmp/brrt-apt.$$
  else
    echo "install: missing system library libusb-1.0.so.0 needed by open3d: run 'sudo apt-get install libusb-1.0-0'" >&2
    exit 1
  fi
fi

# The stamp covers the pins and the compiled core's sources: a change to either reinstalls (and recompiles).
want=$(cat requirements/lock.txt pyproject.toml setup.py src/brrt/planning/*.c src/brrt/learning/*.c | sha256sum | cut -d' ' -f1)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] && [ -x "$VENV/bin/brrt" ]; then
  exit 0
fi
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --upgrade pip wheel
# torch==2.13.0 (CPU build) is pinned in the lock; a looser spec would pull a multi-GB CUDA build.
"$VENV/bin/python" -m pip install -q -r requirements/lock.txt
command -v "${CC:-gcc}" >/dev/null 2>&1 || command -v cc >/dev/null 2>&1 || {
  echo "install: no C compiler found: brrt's planner core (src/brrt/planning/_rrtcore.c) needs one (Debian: apt-get install gcc)" >&2
  exit 1
}
"$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation -e .
"$VENV/bin/python" -c "import open3d, fcl, pinocchio, torch, ompl, rerun, mcap, dvc, hydra, brrt.planning._rrtcore, brrt.learning._warpcore, brrt.learning._geodesiccore" \
  || { echo "install: an installed package fails to import (see above)" >&2; exit 1; }
echo "$want" > "$STAMP"
echo "install: .venv ready" >&2
