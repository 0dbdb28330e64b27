#!/usr/bin/env bash
# Make sure Debian's chromium and chromium-driver are installed for the real-browser tests
# (tests/browser), or fail. Installs them through apt-get when missing (as root, or through
# sudo -n: CI runs as root), the way ensure-redis.sh installs redis-server. Never downloads a
# browser build from elsewhere (no `playwright install`). Exit 0 only when /usr/bin/chromium runs.
set -euo pipefail

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo -n "$@"
  else echo "ensure-chromium: need root (or sudo -n) to run: $*" >&2; return 1
  fi
}

works() {
  [ -x /usr/bin/chromium ] && /usr/bin/chromium --headless --no-sandbox --version >/dev/null 2>&1
}

if works; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "ensure-chromium: chromium is missing and there is no apt-get to install it" >&2
  exit 1
fi
echo "ensure-chromium: installing chromium and chromium-driver with apt-get" >&2
as_root apt-get update -qq
as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
  chromium chromium-driver fonts-dejavu-core
if works; then
  exit 0
fi
echo "ensure-chromium: /usr/bin/chromium does not run" >&2
exit 1
