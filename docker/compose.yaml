# docker compose -f docker/compose.yaml up --build                    one process (the default)
# docker compose -f docker/compose.yaml --profile cluster up --build  Redis + API nodes + workers
#   (scale with: --scale pdemesh-api=2 --scale pdemesh-worker=4)
# The service is published on the host's loopback only; expose it further through a reverse proxy
# that terminates TLS (cpp-httplib 0.11.4 has known header-parsing weaknesses).
services:
  pdemesh-server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: pdemesh-server:latest
    command: ["--workers", "2", "--queue-size", "32", "--job-timeout", "900", "--result-ttl", "86400"]
    # Uncomment to require bearer tokens (one per line in ./tokens.txt):
    # command: ["--workers", "2", "--token-file", "/run/secrets/pdemesh_tokens"]
    # secrets: [pdemesh_tokens]
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - pdemesh-data:/var/lib/pdemesh
    restart: unless-stopped
    stop_grace_period: 10s
    init: true

  # ---- cluster mode (profile "cluster"): job state, queue and events in Redis; the blobs in one
  # volume every node mounts (on several hosts: a network file system, see the README). ----
  redis:
    profiles: ["cluster"]
    image: redis:7.0
    # appendfsync always: every accepted job is in the append-only file before its 202
    # (docs/decisions/scale_out.md); no RDB snapshots, the AOF is the copy. Not published.
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "always", "--save", "",
              "--protected-mode", "no"]
    volumes:
      - pdemesh-redis:/data
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  pdemesh-api:
    profiles: ["cluster"]
    image: pdemesh-server:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["--redis", "redis://redis:6379", "--role", "api", "--queue-size", "256",
              "--result-ttl", "86400"]
    ports:
      - "127.0.0.1:8081:8080"
    volumes:
      - pdemesh-data:/var/lib/pdemesh
    depends_on:
      redis:
        condition: service_healthy
    restart: unless-stopped
    stop_grace_period: 10s
    init: true

  pdemesh-worker:
    profiles: ["cluster"]
    image: pdemesh-server:latest
    # Opens no port (the image's --listen is ignored by this role); one job process per core.
    command: ["--redis", "redis://redis:6379", "--role", "worker", "--workers", "2", "--lease-seconds", "15",
              "--job-timeout", "900"]
    volumes:
      - pdemesh-data:/var/lib/pdemesh
    depends_on:
      redis:
        condition: service_healthy
    restart: unless-stopped
    # Long enough for a running job to be handed back to the queue (its child gets SIGTERM first).
    stop_grace_period: 10s
    init: true
    healthcheck:
      disable: true
volumes:
  pdemesh-data:
  pdemesh-redis:
# secrets:
#   pdemesh_tokens:
#     file: ./tokens.txt
