# syntax=docker/dockerfile:1
# The sgnav image: `docker build -f deploy/Dockerfile -t sgnav:0.1.0 .` from the repository
# root (the context is the whole repository; .dockerignore keeps target/ and the like out).
# Building needs the npm registry and crates.io; the image it makes needs no network.

# 1. The dashboard's third-party libraries (cytoscape.js + fcose, uPlot), bundled from the
#    versions pinned in package-lock.json, as scripts/dashboard_libs.sh does on a
#    developer's machine. build.rs embeds dist/libs.js and dist/libs.css when they exist.
FROM node:20-bookworm-slim AS dashboard
WORKDIR /dashboard
COPY src/api/dashboard/package.json src/api/dashboard/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY src/api/dashboard/libs-entry ./libs-entry
RUN npm run build

# 2. The release binary. Rust 1.88 is the workspace's rust-version; protoc is vendored
#    (protoc-bin-vendored) and TLS uses ring, so nothing beyond the rust image is needed.
FROM rust:1.88-bookworm AS builder
WORKDIR /src
COPY . .
COPY --from=dashboard /dashboard/dist/libs.js /dashboard/dist/libs.css src/api/dashboard/dist/
RUN cargo build --release --locked --bin sgnav \
    && install -m 0755 target/release/sgnav /usr/local/bin/sgnav

# 3. The runtime: Debian 12 slim (the builder's glibc), the system CA store, and an
#    unprivileged user with a fixed UID. The CA store is what sgnav trusts for https://
#    LLM endpoints and for PostgreSQL with sslmode=require.
FROM debian:bookworm-slim
# ca-certificates is left unpinned so that a rebuild gets Debian's current certificates.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 sgnav \
    && useradd --system --uid 10001 --gid 10001 --home-dir /var/lib/sgnav \
       --no-create-home --shell /usr/sbin/nologin sgnav \
    && install -d -o 10001 -g 10001 -m 0750 /var/lib/sgnav
COPY --from=builder /usr/local/bin/sgnav /usr/local/bin/sgnav
USER 10001:10001
# The default store, sqlite://./sgnav-data/sgnav.db, is relative to the working directory:
# here /var/lib/sgnav/sgnav-data/sgnav.db. Mount a volume on /var/lib/sgnav to keep it.
WORKDIR /var/lib/sgnav
EXPOSE 8080
# SIGTERM starts sgnav's drain (server.shutdown_grace_s); give `docker stop` a longer -t
# than twice that (requests, then session actors, may each take the grace period).
STOPSIGNAL SIGTERM
# No HEALTHCHECK: the slim image has no HTTP client to call /healthz with. Kubernetes uses
# its own probes (deploy/kubernetes/); elsewhere probe /healthz and /readyz from outside.
ENTRYPOINT ["sgnav"]
# --listen overrides server.listen from the file and the environment. Serving a
# non-loopback address needs API keys (auth.keys, SGNAV__AUTH__KEYS or auth.keys_file), or
# --insecure; without either, sgnav refuses to start and says why.
CMD ["serve", "--listen", "0.0.0.0:8080"]
