#!/usr/bin/env bash
# Make sure nginx is installed, so that tests/test_deploy.py can run `nginx -t` on
# deploy/nginx.conf. Installs it through apt-get when it is missing (scripts/apt.sh). It is not
# started: the tests only check the configuration.
set -euo pipefail
NAME=ensure-nginx
. "$(dirname "$0")/apt.sh"
export PATH="$PATH:/usr/sbin:/sbin"  # where Debian puts nginx

if command -v nginx >/dev/null 2>&1; then
  exit 0
fi
# policy-rc.d 101: the package must not start a server on port 80 of this machine.
policy=/usr/sbin/policy-rc.d
if [ ! -e "$policy" ] && printf '#!/bin/sh\nexit 101\n' | as_root tee "$policy" >/dev/null; then
  as_root chmod +x "$policy"
  trap 'as_root rm -f "$policy"' EXIT
fi
apt_install nginx || give_up "could not install nginx"
command -v nginx >/dev/null 2>&1 || give_up "nginx is still missing"
