#!/usr/bin/env bash
# Make sure nginx is installed, so that tests/test_deploy.py can run `nginx -t` on
# deploy/nginx.conf, or fail. Installs it through apt-get when it is missing (as root, or
# through sudo -n: CI runs as root). It is not started: the tests only check the configuration.
set -euo pipefail
export PATH="$PATH:/usr/sbin:/sbin"  # where Debian puts nginx

if command -v nginx >/dev/null 2>&1; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "ensure-nginx: nginx is missing and there is no apt-get to install it" >&2
  exit 1
fi
as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo -n "$@"
  else echo "ensure-nginx: need root (or sudo -n) to run: $*" >&2; return 1
  fi
}
echo "ensure-nginx: installing nginx with apt-get" >&2
as_root apt-get update -qq
# policy-rc.d 101: the package must not start a server on port 80 of this machine.
policy=/usr/sbin/policy-rc.d
if [ ! -e "$policy" ]; then
  printf '#!/bin/sh\nexit 101\n' | as_root tee "$policy" >/dev/null
  as_root chmod +x "$policy"
  trap 'as_root rm -f "$policy"' EXIT
fi
as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nginx
command -v nginx >/dev/null 2>&1 || { echo "ensure-nginx: nginx is still missing" >&2; exit 1; }
