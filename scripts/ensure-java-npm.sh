#!/usr/bin/env bash
# Make sure Java and npm are installed for the generated-client tests
# (tests/e2e/test_generated_clients.py: openapi-generator runs on Java, the TypeScript client is
# type-checked with tsc from npm). Installs them through apt-get when missing (scripts/apt.sh).
set -euo pipefail
NAME=ensure-java-npm
. "$(dirname "$0")/apt.sh"

missing=()
command -v java >/dev/null 2>&1 || missing+=(default-jre-headless)
command -v npm >/dev/null 2>&1 || missing+=(npm)
if [ "${#missing[@]}" -eq 0 ]; then
  exit 0
fi
apt_install "${missing[@]}" || give_up "could not install ${missing[*]}"
command -v java >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 || give_up "java or npm is still missing"
