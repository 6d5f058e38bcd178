# fusion-nav service image: a multi-stage build, a small non-root runtime.
#
#   docker build -f docker/Dockerfile -t fusion-nav:0.1.0 .      (from the repository root)
#   docker compose -f docker/docker-compose.yml up                 (builds and runs it)
#
# The runtime is distroless (glibc, libgcc, no shell, no package manager), so the
# healthcheck is the binary's own `fusion-nav healthcheck` rather than curl.

ARG RUST_IMAGE=rust:1-slim-bookworm
ARG RUNTIME_IMAGE=gcr.io/distroless/cc-debian12:nonroot

FROM ${RUST_IMAGE} AS builder
WORKDIR /src
# A smaller, symbol-free binary than the repository's release profile (which keeps
# line tables for profiling).
ENV CARGO_PROFILE_RELEASE_DEBUG=0 \
    CARGO_PROFILE_RELEASE_STRIP=symbols \
    CARGO_TERM_COLOR=never

# Dependency layer: compile every dependency against stub sources, so a change under
# src/ rebuilds only the crate itself. The stubs mirror the targets Cargo.toml declares
# (Cargo reads them all before building any): the crate roots, the benches, the `api`
# test, and a stub for every other `[[test]]` and `[[example]]` it names. The test and
# example stubs stay for the real build, which does not need tests/ or examples/.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches tests/api examples \
 && echo 'fn main() {}' > src/main.rs \
 && echo '' > src/lib.rs \
 && echo 'fn main() {}' > benches/astar.rs \
 && echo 'fn main() {}' > benches/dwa.rs \
 && echo 'fn main() {}' > benches/scan.rs \
 && echo '' > tests/api/main.rs \
 && for t in $(sed -n '/^\[\[test\]\]/,/^$/s/^name = "\(.*\)"/\1/p' Cargo.toml); do \
      [ -d "tests/$t" ] || echo '' > "tests/$t.rs"; done \
 && for e in $(sed -n '/^\[\[example\]\]/,/^$/s/^name = "\(.*\)"/\1/p' Cargo.toml); do \
      echo 'fn main() {}' > "examples/$e.rs"; done \
 && cargo build --release --locked --bin fusion-nav \
 && rm -rf src benches

COPY src src
COPY benches benches
# COPY keeps the context's modification times, which can be older than the stub build:
# touch the crate roots so Cargo rebuilds the real crate.
RUN touch src/main.rs src/lib.rs \
 && cargo build --release --locked --bin fusion-nav \
 && install -D -m 0755 target/release/fusion-nav /out/usr/local/bin/fusion-nav \
 && install -d -m 0755 -o 65532 -g 65532 /out/data

FROM ${RUNTIME_IMAGE} AS runtime
LABEL org.opencontainers.image.title="fusion-nav" \
      org.opencontainers.image.description="Path-planning service for mobile robots: improved A* fused with an optimised DWA" \
      org.opencontainers.image.licenses="MIT OR Apache-2.0"
WORKDIR /app
COPY --from=builder /out/usr/local/bin/fusion-nav /usr/local/bin/fusion-nav
COPY --chown=65532:65532 maps /app/maps
# The data dir exists and belongs to the runtime user, so a fresh named volume mounted
# on it inherits that owner.
COPY --from=builder --chown=65532:65532 /out/data /data

ENV FUSION_NAV_ADDR=0.0.0.0:8080 \
    FUSION_NAV_DATA_DIR=/data \
    FUSION_NAV_MAPS_DIR=/app/maps \
    FUSION_NAV_LOG_FORMAT=json \
    RUST_LOG=info

# distroless's "nonroot" user.
USER 65532:65532
EXPOSE 8080
VOLUME /data

# Without --url the probe targets /healthz on the port of FUSION_NAV_ADDR.
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["/usr/local/bin/fusion-nav", "healthcheck", "--timeout-ms", "2000"]

# SIGTERM (docker stop) starts the service's graceful shutdown: stop accepting, close
# every WebSocket with a close frame, let in-flight plans finish within the grace period.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/fusion-nav"]
CMD ["serve"]
