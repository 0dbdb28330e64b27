#!/usr/bin/env bash
# Make sure a Redis server answers on 127.0.0.1:6379 for the Redis-backed tests, or fail.
# Installs redis-server through apt-get when it is missing (as root, or through sudo -n: CI runs
# as root), then starts it without persistence. Exit status 0 only when Redis answers PING.
set -euo pipefail

answers() {
  command -v redis-cli >/dev/null 2>&1 && redis-cli -h 127.0.0.1 -p 6379 ping 2>/dev/null | grep -q PONG
}

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo -n "$@"
  else echo "ensure-redis: need root (or sudo -n) to run: $*" >&2; return 1
  fi
}

if answers; then
  exit 0
fi
if ! command -v redis-server >/dev/null 2>&1 || ! command -v redis-cli >/dev/null 2>&1; then
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "ensure-redis: redis-server is missing and there is no apt-get to install it" >&2
    exit 1
  fi
  echo "ensure-redis: installing redis-server with apt-get" >&2
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends redis-server
fi
# The package may have started one already (systemd); otherwise start ours.
if ! answers; then
  dir=$(mktemp -d /tmp/gyrodrift-redis.XXXXXX)
  redis-server --daemonize yes --bind 127.0.0.1 --port 6379 --save "" --appendonly no \
    --dir "$dir" --logfile "$dir/redis.log"
fi
for _ in $(seq 100); do
  if answers; then exit 0; fi
  sleep 0.1
done
echo "ensure-redis: redis-server did not answer on 127.0.0.1:6379" >&2
exit 1
