# A lab: two replicas of the service sharing one Redis cache, behind nginx on port 8080.
#   docker compose up --build       then   curl http://127.0.0.1:8080/readyz
# Scale-out beyond two replicas: add a service like replica-b and a server line in nginx.conf.
name: gyrodrift

x-replica: &replica
  build: .
  image: gyrodrift:latest
  restart: unless-stopped
  environment:
    GYRODRIFT_REDIS_URL: redis://redis:6379/0
    GYRODRIFT_COMPUTE_PROCESSES: "2"
    GYRODRIFT_CACHE_BYTES: "268435456"
    GYRODRIFT_MAX_BODY_BYTES: "134217728"
    GYRODRIFT_COMPUTE_TIMEOUT_S: "120"
    GYRODRIFT_LOG_FORMAT: json
    # GYRODRIFT_API_KEYS: "key-one,key-two"
  expose:
    - "8000"
  depends_on:
    redis:
      condition: service_healthy
  healthcheck:
    test:
      - CMD
      - python
      - -c
      - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=3)"
    interval: 10s
    timeout: 5s
    start_period: 30s
    retries: 3
  stop_grace_period: 40s

services:
  redis:
    image: redis:7-alpine
    restart: unless-stopped
    command:
      - redis-server
      - --maxmemory
      - 512mb
      - --maxmemory-policy
      - allkeys-lru
      - --save
      - ""
      - --appendonly
      - "no"
    expose:
      - "6379"
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 5

  replica-a: *replica

  # Job workers (POST /v1/jobs): Celery over the same Redis; scale with --scale worker=N.
  worker:
    build: .
    image: gyrodrift:latest
    restart: unless-stopped
    command: ["python", "-m", "app.worker"]
    environment:
      GYRODRIFT_REDIS_URL: redis://redis:6379/0
      GYRODRIFT_JOBS_WORKER_CONCURRENCY: "2"
      GYRODRIFT_LOG_FORMAT: json
    deploy:
      replicas: 2
    healthcheck:  # some worker on the queue answers a ping
      test: ["CMD", "python", "-m", "celery", "--app", "app.worker:celery", "inspect", "ping", "--timeout", "5"]
      interval: 30s
      timeout: 10s
      start_period: 30s
      retries: 3
    depends_on:
      redis:
        condition: service_healthy
    stop_grace_period: 40s

  replica-b: *replica

  proxy:
    image: nginx:1.27-alpine
    restart: unless-stopped
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "8080:8080"
    depends_on:
      replica-a:
        condition: service_healthy
      replica-b:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 5s
      retries: 3
