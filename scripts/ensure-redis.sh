#!/usr/bin/env bash
# Make sure a Redis server answers on 127.0.0.1:6379 for the Redis-backed tests. Installs
# redis-server through apt-get when it is missing (scripts/apt.sh), then starts it without
# persistence.
set -euo pipefail
NAME=ensure-redis
. "$(dirname "$0")/apt.sh"

answers() {
  command -v redis-cli >/dev/null 2>&1 && redis-cli -h 127.0.0.1 -p 6379 ping 2>/dev/null | grep -q PONG
}

if answers; then
  exit 0
fi
if ! command -v redis-server >/dev/null 2>&1 || ! command -v redis-cli >/dev/null 2>&1; then
  apt_install redis-server || give_up "could not install redis-server"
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
give_up "redis-server did not answer on 127.0.0.1:6379"
