#!/usr/bin/env bash
# Make sure `python3 -m venv` can create a virtualenv with pip: Debian's python3 needs the
# python3-venv package for that (scripts/apt.sh). Needed by every make target, so its absence
# is a failure in CI and out of it.
set -euo pipefail
NAME=ensure-python-venv
. "$(dirname "$0")/apt.sh"

PY="${1:-python3}"
if "$PY" -c 'import ensurepip, venv' >/dev/null 2>&1; then
  exit 0
fi
apt_install python3-venv || { echo "$NAME: cannot make a virtualenv with $PY" >&2; exit 1; }
