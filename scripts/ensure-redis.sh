#!/usr/bin/env bash
# Make sure a Redis server answers on 127.0.0.1:6379 for the Redis-backed tests.
# This machine kind starts one before the session; CI may find it stopped, so start it
# the way the machine does. Without redis-server installed the Redis tests skip themselves.
set -u
if command -v redis-cli >/dev/null 2>&1 && redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1; then
  exit 0
fi
if command -v redis-server >/dev/null 2>&1; then
  mkdir -p /var/lib/redis /var/log/redis 2>/dev/null || true
  redis-server --daemonize yes --bind 127.0.0.1 -::1 --port 6379 --save "" --appendonly no \
    --dir /var/lib/redis --logfile /var/log/redis/ci.log || true
  for _ in $(seq 50); do
    redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1 && exit 0
    sleep 0.1
  done
fi
echo "ensure-redis: no Redis on 127.0.0.1:6379; Redis tests will be skipped" >&2
exit 0
