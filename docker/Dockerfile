# pdemesh-server in a container: build on Debian bookworm, run on bookworm-slim.
#
#   docker build -f docker/Dockerfile -t pdemesh-server .        (from the repository root)
#   docker run -p 127.0.0.1:8080:8080 -v pdemesh-data:/var/lib/pdemesh pdemesh-server
#
# Written by reading, not by running: no Docker engine was available where it was made.

# ---- build ---------------------------------------------------------------------------------------
FROM debian:bookworm AS build
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      build-essential cmake ninja-build pkg-config ca-certificates \
      libcpp-httplib-dev libssl-dev nlohmann-json3-dev libtinygltf-dev libdraco-dev libeigen3-dev \
      libspng-dev libturbojpeg0-dev libhiredis-dev \
      nodejs npm \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPDEMESH_BUILD_TESTS=OFF \
 && cmake --build /build --target pdemesh-server pdemesh
# The viewer's static files and three.js (runtime dependency only; no test tooling).
RUN mkdir -p /out/web \
 && cp -r web/. /out/web/ \
 && rm -rf /out/web/node_modules \
 && cd /out/web && npm ci --omit=dev --no-audit --no-fund --loglevel=error

# ---- runtime -------------------------------------------------------------------------------------
FROM debian:bookworm-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libcpp-httplib0.11 libdraco7 libspng0 libturbojpeg0 libhiredis0.14 curl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --home-dir /var/lib/pdemesh --shell /usr/sbin/nologin pdemesh \
 && mkdir -p /var/lib/pdemesh && chown pdemesh:pdemesh /var/lib/pdemesh
COPY --from=build /build/pdemesh-server /build/pdemesh /usr/local/bin/
COPY --from=build /out/web /usr/share/pdemesh/web
USER pdemesh
VOLUME ["/var/lib/pdemesh"]
EXPOSE 8080
# Inside the container the server must listen on all interfaces to be reachable; publish the port on
# the host's loopback (as compose.yaml does) or behind a TLS-terminating reverse proxy.
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["pdemesh-server", "--listen", "0.0.0.0:8080", "--data", "/var/lib/pdemesh", \
            "--web-root", "/usr/share/pdemesh/web"]
CMD ["--workers", "2"]
