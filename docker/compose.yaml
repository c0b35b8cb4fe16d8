# docker compose -f docker/compose.yaml up --build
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
volumes:
  pdemesh-data:
# secrets:
#   pdemesh_tokens:
#     file: ./tokens.txt
