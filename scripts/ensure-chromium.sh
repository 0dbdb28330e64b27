#!/usr/bin/env bash
# Make sure Debian's chromium and chromium-driver are installed for the real-browser tests
# (tests/browser). Installs them through apt-get when missing (scripts/apt.sh), the way
# ensure-redis.sh installs redis-server. Never downloads a browser build from elsewhere (no
# `playwright install`).
set -euo pipefail
NAME=ensure-chromium
. "$(dirname "$0")/apt.sh"

works() {
  [ -x /usr/bin/chromium ] && /usr/bin/chromium --headless --no-sandbox --version >/dev/null 2>&1
}

if works; then
  exit 0
fi
apt_install chromium chromium-driver fonts-dejavu-core || give_up "could not install chromium"
works || give_up "/usr/bin/chromium does not run"
