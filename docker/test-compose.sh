#!/usr/bin/env bash
# Proves the docker compose deployment end to end on this machine, without a container
# registry: builds docker/Dockerfile through docker/docker-compose.yml, runs it, and checks
# what a user relies on (API, WebSocket sessions, the named volume, graceful stop, non-root
# and read-only, the metrics file). Exits 0 only if every check held. Run as root from
# anywhere:
#
#   bash docker/test-compose.sh
#
# Needs: a Debian host with the docker engine (dockerd), the docker CLI with compose v2
# (`docker compose`, or a v2 `docker-compose`), debootstrap, python3 (venv), rustup's or a
# plain Rust toolchain and cargo with this crate's dependencies in its cache (cargo vendor).
#
# The base images the Dockerfile names (rust:1-slim-bookworm,
# gcr.io/distroless/cc-debian12:nonroot, and the Prometheus image of the metrics file) are
# not pulled: stand-ins are made from Debian packages (debootstrap) and tagged with those
# very names, so the Dockerfile and compose files under test are the ones a user runs. A
# tag that already exists and is not a stand-in of this script is used as it is and left
# alone. The builder stand-in carries the host's Rust toolchain and the crate's vendored
# dependencies, with Cargo set offline in its CARGO_HOME; see docs/deployment.md.
#
# Environment:
#   FUSION_NAV_TEST_PORT      host port for the service (default 18480; Prometheus: +1)
#   FUSION_NAV_STANDIN_CACHE  folder to keep the debootstrap tarball in between runs
#                             (default: none, made afresh each run)
#   FUSION_NAV_DEBIAN_MIRROR  mirror for debootstrap (default: debootstrap's own)
#   FUSION_NAV_KEEP_IMAGES=1  keep the stand-ins and the built image (faster reruns)
#   FUSION_NAV_TEST_NICE      niceness of the image build (default 10)
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$REPO"

COMPOSE_FILE=docker/docker-compose.yml
METRICS_FILE=docker/docker-compose.metrics.yml
SERVICE=fusion-nav
SUITE=bookworm
PORT=${FUSION_NAV_TEST_PORT:-18480}
PROM_PORT=$((PORT + 1))
BASE=http://127.0.0.1:$PORT
NICE=${FUSION_NAV_TEST_NICE:-10}
STANDIN_LABEL=org.fusion-nav.standin
# The warehouse route of the README's table of bundled maps.
START=2.0,1.0
GOAL=17.0,13.0

# The base image names, read from the files under test.
RUST_IMAGE=$(sed -n 's/^ARG RUST_IMAGE=//p' docker/Dockerfile)
RUNTIME_IMAGE=$(sed -n 's/^ARG RUNTIME_IMAGE=//p' docker/Dockerfile)
PROM_IMAGE=$(sed -n 's/^ *image: *\(.*prometheus.*\)$/\1/p' "$METRICS_FILE" | head -n1)
APP_IMAGE=$(sed -n 's/^ *image: *\(fusion-nav:.*\)$/\1/p' "$COMPOSE_FILE" | head -n1)

WORK=$(mktemp -d /tmp/fusion-nav-compose.XXXXXX)
STARTED_DOCKERD=""
CREATED_IMAGES=()
HOLD_PID=""
COMPOSE=()
STEP_NAMES=()
STEP_TIMES=()
T0=$(date +%s.%N)

log() { printf '%s %s\n' "$(date -u +%H:%M:%S)" "$*"; }
PASSED=0
FAILED=0
fail() { FAILED=1; log "FAIL: $*"; exit 1; }
check() { PASSED=$((PASSED + 1)); log "ok: $*"; }
elapsed() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }

# Runs one step, timing it.
step() {
  local name=$1
  shift
  log "== step: $name"
  local t
  t=$(date +%s.%N)
  "$@"
  local took
  took=$(elapsed "$t")
  STEP_NAMES+=("$name")
  STEP_TIMES+=("$took")
  log "-- $name: ${took} s"
}

summary() {
  local i
  echo "---- step times"
  for i in "${!STEP_NAMES[@]}"; do
    printf '%8s s  %s\n' "${STEP_TIMES[$i]}" "${STEP_NAMES[$i]}"
  done
  printf '%8s s  total\n' "$(elapsed "$T0")"
}

compose() { "${COMPOSE[@]}" -f "$COMPOSE_FILE" "$@"; }
compose_metrics() { "${COMPOSE[@]}" -f "$COMPOSE_FILE" -f "$METRICS_FILE" "$@"; }
container() { compose ps -a -q "$SERVICE"; }

cleanup() {
  local status=$?
  set +e
  trap - EXIT
  log "== cleanup (exit status $status)"
  if [ -n "$HOLD_PID" ]; then kill "$HOLD_PID" 2>/dev/null; wait "$HOLD_PID" 2>/dev/null; fi
  if [ ${#COMPOSE[@]} -gt 0 ] && docker info >/dev/null 2>&1; then
    if [ "$status" -ne 0 ]; then
      log "service logs (last 40 lines):"
      compose_metrics logs --no-color --tail 40 2>/dev/null
    fi
    compose_metrics down -v --remove-orphans --timeout 20 >/dev/null 2>&1
    if [ "${FUSION_NAV_KEEP_IMAGES:-}" != 1 ]; then
      docker image rm "$APP_IMAGE" >/dev/null 2>&1
      local image
      for image in "${CREATED_IMAGES[@]}"; do docker image rm "$image" >/dev/null 2>&1; done
      # The builder stage's layers (untagged once the image is gone).
      docker image prune -f --filter "label=org.opencontainers.image.title=fusion-nav" >/dev/null 2>&1
      if [ -n "$STARTED_DOCKERD" ]; then docker builder prune -af >/dev/null 2>&1; fi
    fi
  fi
  if [ -n "$STARTED_DOCKERD" ]; then
    log "stopping the dockerd this script started (pid $STARTED_DOCKERD)"
    kill "$STARTED_DOCKERD" 2>/dev/null
    local i
    for i in $(seq 1 30); do kill -0 "$STARTED_DOCKERD" 2>/dev/null || break; sleep 1; done
  fi
  rm -rf "$WORK"
  summary
  if [ "$status" -ne 0 ] && [ "$FAILED" = 0 ]; then FAILED=1; fi
  if [ "$status" -eq 0 ]; then log "all checks held"; else log "FAILED (exit status $status)"; fi
  echo "test-compose: $PASSED passed, $FAILED failed"
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# ---- step 1: the engine and the compose CLI

start_dockerd() {
  if docker info >/dev/null 2>&1; then
    log "dockerd is already running"
  else
    command -v dockerd >/dev/null || fail "no dockerd (apt-get install docker.io)"
    log "starting dockerd"
    dockerd >"$WORK/dockerd.log" 2>&1 &
    STARTED_DOCKERD=$!
    local i
    for i in $(seq 1 60); do
      docker info >/dev/null 2>&1 && break
      kill -0 "$STARTED_DOCKERD" 2>/dev/null || { cat "$WORK/dockerd.log"; fail "dockerd exited"; }
      sleep 1
    done
    docker info >/dev/null 2>&1 || fail "dockerd did not come up in 60 s"
  fi
  log "engine $(docker version -f '{{.Server.Version}}'), client $(docker version -f '{{.Client.Version}}')"
  # The compose files use the compose specification's top-level `name`, which compose v1
  # (the Python docker-compose, end of life) rejects.
  if docker compose version >/dev/null 2>&1; then
    COMPOSE=(docker compose)
  elif command -v docker-compose >/dev/null && docker-compose version --short 2>/dev/null | grep -q '^v\?2'; then
    COMPOSE=(docker-compose)
  else
    fail "compose v2 is needed: neither \`docker compose\` nor a v2 \`docker-compose\` was found"
  fi
  log "compose: ${COMPOSE[*]} $("${COMPOSE[@]}" version --short)"
}

# ---- step 2: stand-ins for the base images

# True if the image exists and was not made by this script (a real base image).
foreign_image() {
  local label
  label=$(docker image inspect -f "{{index .Config.Labels \"$STANDIN_LABEL\"}}" "$1" 2>/dev/null) || return 1
  [ "$label" != 1 ]
}

# What a stand-in is made from: a kept stand-in with the same key is reused.
standin_key() {
  case $1 in
    "$RUST_IMAGE") echo "$SUITE $(host_rustc --version) $(sha256sum Cargo.lock | cut -c1-16)" | tr -c 'A-Za-z0-9.\n-' _ ;;
    *) echo "$SUITE" ;;
  esac
}

kept_standin() {
  local key
  key=$(docker image inspect -f "{{index .Config.Labels \"$STANDIN_LABEL.key\"}}" "$1" 2>/dev/null) || return 1
  [ "$key" = "$(standin_key "$1")" ]
}

host_sysroot() {
  if command -v rustup >/dev/null; then rustup run stable rustc --print sysroot; else rustc --print sysroot; fi
}

host_rustc() { "$(host_sysroot)/bin/rustc" "$@"; }

debootstrap_rootfs() {
  local tarball=""
  if [ -n "${FUSION_NAV_STANDIN_CACHE:-}" ]; then
    mkdir -p "$FUSION_NAV_STANDIN_CACHE"
    tarball=$FUSION_NAV_STANDIN_CACHE/$SUITE-minbase-build.tar
  fi
  mkdir -p "$WORK/rootfs"
  if [ -n "$tarball" ] && [ -s "$tarball" ]; then
    log "debootstrap rootfs from the cache $tarball"
    tar -C "$WORK/rootfs" -xf "$tarball"
    return
  fi
  command -v debootstrap >/dev/null || fail "no debootstrap (apt-get install debootstrap)"
  log "debootstrap --variant=minbase $SUITE (gcc, libc6-dev, ca-certificates)"
  # shellcheck disable=SC2086 # the mirror is optional
  nice -n "$NICE" debootstrap --variant=minbase --include=gcc,libc6-dev,ca-certificates \
    "$SUITE" "$WORK/rootfs" ${FUSION_NAV_DEBIAN_MIRROR:-} >"$WORK/debootstrap.log" 2>&1 \
    || { tail -n 20 "$WORK/debootstrap.log"; fail "debootstrap $SUITE failed"; }
  rm -rf "$WORK/rootfs/var/cache/apt/archives"/*.deb "$WORK/rootfs/var/lib/apt/lists"/*_Packages
  if [ -n "$tarball" ]; then tar -C "$WORK/rootfs" -cf "$tarball" .; fi
}

# rust:1-slim-bookworm: Debian with gcc, the host's Rust toolchain, and a CARGO_HOME that
# builds this crate offline from vendored sources.
make_builder_standin() {
  local sysroot version root=$WORK/rootfs
  sysroot=$(host_sysroot)
  version=$("$sysroot/bin/rustc" --version | awk '{print $2}')
  log "builder stand-in: rustc $version from the host, dependencies vendored from Cargo.lock"
  local toolchain=/usr/local/rustup/toolchains/stable-x86_64-unknown-linux-gnu
  mkdir -p "$root$toolchain" "$root/usr/local/cargo/bin"
  # The toolchain without its docs.
  tar -C "$sysroot" -cf - --exclude=./share/doc --exclude=./share/man . | tar -C "$root$toolchain" -xf -
  local tool
  for tool in cargo rustc rustdoc; do ln -sf "$toolchain/bin/$tool" "$root/usr/local/cargo/bin/$tool"; done
  "$sysroot/bin/cargo" vendor --locked --offline --versioned-dirs --quiet "$root/usr/local/cargo/vendor" >/dev/null 2>&1 \
    || "$sysroot/bin/cargo" vendor --locked --versioned-dirs --quiet "$root/usr/local/cargo/vendor" >/dev/null \
    || fail "cargo vendor failed"
  cat >"$root/usr/local/cargo/config.toml" <<'EOF'
# Stand-in builder image: crates come from the vendored copy, never the network.
[source.crates-io]
replace-with = "vendored-sources"

[source.vendored-sources]
directory = "/usr/local/cargo/vendor"

[net]
offline = true
EOF
  tar -C "$root" -c . | docker import \
    -c "ENV PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin" \
    -c "ENV RUSTUP_HOME=/usr/local/rustup" -c "ENV CARGO_HOME=/usr/local/cargo" \
    -c "ENV RUST_VERSION=$version" -c "ENV CARGO_NET_OFFLINE=true" \
    -c "LABEL $STANDIN_LABEL=1" -c "LABEL $STANDIN_LABEL.key=$(standin_key "$RUST_IMAGE")" -c 'CMD ["bash"]' \
    -m "stand-in for $RUST_IMAGE (docker/test-compose.sh)" - "$RUST_IMAGE" >/dev/null
  CREATED_IMAGES+=("$RUST_IMAGE")
  rm -rf "${root:?}$toolchain" "$root/usr/local/cargo"
}

# Copies the files of Debian packages (from the debootstrap rootfs) into a new tree, at
# their canonical (merged-/usr) locations, without docs, locales and gconv modules.
copy_packages() {
  local src=$1 dest=$2
  shift 2
  local path dir real
  dpkg-query --admindir="$src/var/lib/dpkg" -L "$@" | while read -r path; do
    case $path in
      /usr/share/doc/* | /usr/share/lintian/* | /usr/share/locale/* | */gconv/* | /usr/share/man/*) continue ;;
    esac
    [ -d "$src$path" ] && [ ! -L "$src$path" ] && continue
    [ -e "$src$path" ] || [ -L "$src$path" ] || continue
    dir=$(dirname "$path")
    real=$(cd "$src$dir" && pwd -P)
    real=${real#"$src"}
    mkdir -p "$dest$real"
    cp -a "$src$path" "$dest$real/"
  done
}

# A distroless-like tree: glibc, libgcc, CA certificates, root/nonroot/nobody, no shell.
distroless_tree() {
  local tree=$1 src=$WORK/rootfs
  mkdir -p "$tree/usr/bin" "$tree/usr/lib" "$tree/usr/lib64" "$tree/usr/sbin" \
    "$tree/etc/ssl/certs" "$tree/tmp" "$tree/home/nonroot" "$tree/root"
  ln -s usr/bin "$tree/bin"
  ln -s usr/lib "$tree/lib"
  ln -s usr/lib64 "$tree/lib64"
  ln -s usr/sbin "$tree/sbin"
  copy_packages "$src" "$tree" libc6 libgcc-s1
  cp "$src/etc/ssl/certs/ca-certificates.crt" "$tree/etc/ssl/certs/"
  cat >"$tree/etc/passwd" <<'EOF'
root:x:0:0:root:/root:/sbin/nologin
nobody:x:65534:65534:nobody:/nonexistent:/sbin/nologin
nonroot:x:65532:65532:nonroot:/home/nonroot:/sbin/nologin
EOF
  cat >"$tree/etc/group" <<'EOF'
root:x:0:
nobody:x:65534:
nonroot:x:65532:
EOF
  echo 'hosts: files dns' >"$tree/etc/nsswitch.conf"
  chmod 1777 "$tree/tmp"
  chmod 700 "$tree/root"
  chown 65532:65532 "$tree/home/nonroot"
  [ ! -e "$tree/bin/sh" ] || fail "the distroless stand-in has a shell"
}

make_runtime_standin() {
  log "runtime stand-in: glibc, libgcc-s1, CA certificates, user nonroot (65532), no shell"
  local tree=$WORK/distroless
  distroless_tree "$tree"
  tar -C "$tree" -c . | docker import \
    -c "ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin" \
    -c "ENV SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt" \
    -c "USER 65532" -c "WORKDIR /home/nonroot" -c "LABEL $STANDIN_LABEL=1" \
    -c "LABEL $STANDIN_LABEL.key=$(standin_key "$RUNTIME_IMAGE")" \
    -m "stand-in for $RUNTIME_IMAGE (docker/test-compose.sh)" - "$RUNTIME_IMAGE" >/dev/null
  CREATED_IMAGES+=("$RUNTIME_IMAGE")
}

# The Prometheus image: Debian's prometheus binary on the distroless-like tree, laid out
# as the upstream image is (/bin/prometheus, /etc/prometheus, /prometheus, user nobody).
make_prometheus_standin() {
  log "Prometheus stand-in: Debian's prometheus package"
  local tree=$WORK/prometheus
  distroless_tree "$tree"
  (cd "$WORK" && apt-get download prometheus >/dev/null 2>&1) \
    || { apt-get update >/dev/null && (cd "$WORK" && apt-get download prometheus >/dev/null); } \
    || fail "apt-get download prometheus failed"
  dpkg -x "$WORK"/prometheus_*.deb "$WORK/prometheus-deb"
  install -m 0755 "$WORK/prometheus-deb/usr/bin/prometheus" "$tree/usr/bin/prometheus"
  mkdir -p "$tree/etc/prometheus" "$tree/prometheus"
  printf 'scrape_configs: []\n' >"$tree/etc/prometheus/prometheus.yml"
  chown 65534:65534 "$tree/prometheus"
  tar -C "$tree" -c . | docker import \
    -c "USER nobody" -c "WORKDIR /prometheus" -c "EXPOSE 9090" -c "VOLUME /prometheus" \
    -c 'ENTRYPOINT ["/bin/prometheus"]' \
    -c 'CMD ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus"]' \
    -c "LABEL $STANDIN_LABEL=1" -c "LABEL $STANDIN_LABEL.key=$(standin_key "$PROM_IMAGE")" \
    -m "stand-in for $PROM_IMAGE (docker/test-compose.sh)" - "$PROM_IMAGE" >/dev/null
  CREATED_IMAGES+=("$PROM_IMAGE")
}

make_standins() {
  local need=()
  local image
  for image in "$RUST_IMAGE" "$RUNTIME_IMAGE" "$PROM_IMAGE"; do
    if foreign_image "$image"; then
      log "$image exists and is not a stand-in: used as it is"
    elif kept_standin "$image"; then
      log "$image: the stand-in kept from an earlier run (FUSION_NAV_KEEP_IMAGES=1) is reused"
      CREATED_IMAGES+=("$image")
    else
      need+=("$image")
    fi
  done
  [ ${#need[@]} -gt 0 ] || return 0
  debootstrap_rootfs
  # The runtime and Prometheus trees are taken from the rootfs before the toolchain goes in.
  if [[ " ${need[*]} " == *" $RUNTIME_IMAGE "* ]]; then make_runtime_standin; fi
  if [[ " ${need[*]} " == *" $PROM_IMAGE "* ]]; then make_prometheus_standin; fi
  if [[ " ${need[*]} " == *" $RUST_IMAGE "* ]]; then make_builder_standin; fi
  rm -rf "$WORK/rootfs" "$WORK/distroless" "$WORK/prometheus" "$WORK/prometheus-deb"
}

# ---- step 3: build and start

wait_healthy() {
  local id status i
  id=$(container)
  [ -n "$id" ] || fail "no $SERVICE container"
  for i in $(seq 1 90); do
    status=$(docker inspect -f '{{.State.Health.Status}}' "$id")
    [ "$status" = healthy ] && { check "container healthy after ${i} s"; return 0; }
    [ "$(docker inspect -f '{{.State.Running}}' "$id")" = true ] || fail "the container exited"
    sleep 1
  done
  fail "not healthy after 90 s (status: $status)"
}

compose_build_up() {
  log "compose up --build -d (image build at nice $NICE)"
  nice -n "$NICE" "${COMPOSE[@]}" -f "$COMPOSE_FILE" build --progress plain >"$WORK/build.log" 2>&1 \
    || { tail -n 60 "$WORK/build.log"; fail "the image build failed"; }
  grep -E 'Finished|Compiling fusion-nav' "$WORK/build.log" | sed 's/^/   build: /' || true
  compose up --build -d
  wait_healthy
}

# ---- step 4: the API and a WebSocket session

python_client() {
  python3 -m venv "$WORK/venv"
  "$WORK/venv/bin/pip" install --quiet --disable-pip-version-check 'websockets>=13'
}

client() { "$WORK/venv/bin/python" "$REPO/docker/compose_client.py" "$1" "$BASE" "${@:2}"; }

exercise_api() {
  python_client
  client unauthorized || fail "/v1 answered without the token"
  check "/v1 refuses a request without the bearer token (401)"
  MAP_ID=$(client upload maps/warehouse.yaml compose-test) || fail "ROS map upload"
  check "uploaded maps/warehouse.yaml as $MAP_ID"
  client plan "$MAP_ID" "$START" "$GOAL" || fail "POST /v1/plan"
  check "planned $START -> $GOAL on $MAP_ID"
  client drive "$MAP_ID" "$START" "$GOAL" || fail "the WebSocket session did not arrive"
  check "WebSocket session drove the simulated robot to the goal (arrived)"
}

# ---- step 5: the named volume

volume_name() { echo "$(compose config --format json | python3 -c 'import json,sys; print(json.load(sys.stdin)["name"])')_fusion-nav-data"; }

volume_persistence() {
  local volume
  volume=$(volume_name)
  compose down
  docker volume inspect "$volume" >/dev/null || fail "down removed $volume"
  compose up -d
  wait_healthy
  client has-map "$MAP_ID" || fail "$MAP_ID lost across down/up"
  check "down then up keeps the uploaded map ($volume)"
  compose down -v
  if docker volume inspect "$volume" >/dev/null 2>&1; then fail "down -v kept $volume"; fi
  compose up -d
  wait_healthy
  local rc=0
  client has-map "$MAP_ID" || rc=$?
  [ "$rc" = 3 ] || fail "$MAP_ID still there after down -v (rc $rc)"
  check "down -v deletes the volume and the uploaded map with it"
  MAP_ID=$(client upload maps/warehouse.yaml compose-test) || fail "ROS map upload"
}

# ---- step 7: non-root, read-only, limits

hardening() {
  local id user readonly uid caps cpus memory
  id=$(container)
  user=$(docker inspect -f '{{.Config.User}}' "$id")
  readonly=$(docker inspect -f '{{.HostConfig.ReadonlyRootfs}}' "$id")
  caps=$(docker inspect -f '{{.HostConfig.CapDrop}}' "$id")
  cpus=$(docker inspect -f '{{.HostConfig.NanoCpus}}' "$id")
  memory=$(docker inspect -f '{{.HostConfig.Memory}}' "$id")
  uid=$(docker top "$id" -o pid,uid,comm | awk '$3 == "fusion-nav" { print $2 }')
  [ -n "$user" ] && [ "${user%%:*}" != 0 ] && [ "${user%%:*}" != root ] || fail "Config.User '$user'"
  [ "$uid" = 65532 ] || fail "the service runs as uid '$uid'"
  check "runs as a non-root user (User $user, process uid $uid)"
  [ "$readonly" = true ] || fail "ReadonlyRootfs $readonly"
  check "root filesystem is read-only"
  [[ $caps == *ALL* ]] || fail "CapDrop $caps"
  check "all capabilities dropped ($caps)"
  [ "$cpus" -gt 0 ] && [ "$memory" -gt 0 ] || fail "no limits: NanoCpus $cpus Memory $memory"
  check "limits: $(awk -v n="$cpus" 'BEGIN { print n / 1e9 }') CPUs, $((memory / 1024 / 1024)) MiB"
  if docker exec "$id" /bin/sh -c true >/dev/null 2>&1; then fail "the runtime image has a shell"; fi
  check "the runtime image has no shell"
}

# ---- step 6: docker stop closes sessions with 1001 within the grace period

graceful_stop() {
  local id grace t took code ready=$WORK/session-ready
  id=$(container)
  grace=$(docker inspect -f '{{.Config.StopTimeout}}' "$id")
  client hold "$MAP_ID" "$START" "$GOAL" "$ready" >"$WORK/hold.log" 2>&1 &
  HOLD_PID=$!
  local i
  for i in $(seq 1 20); do [ -s "$ready" ] && break; sleep 0.5; done
  [ -s "$ready" ] || { cat "$WORK/hold.log"; fail "the session did not start"; }
  log "session $(cat "$ready") open; docker stop (grace ${grace} s)"
  t=$(date +%s.%N)
  docker stop "$id" >/dev/null
  took=$(elapsed "$t")
  local rc=0
  wait "$HOLD_PID" || rc=$?
  HOLD_PID=""
  cat "$WORK/hold.log"
  [ "$rc" = 0 ] || fail "the open session was not closed with 1001"
  check "docker stop closed the open session with close code 1001"
  code=$(docker inspect -f '{{.State.ExitCode}}' "$id")
  [ "$code" = 0 ] || fail "exit code $code after docker stop (137 = killed after the grace period)"
  awk -v t="$took" -v g="$grace" 'BEGIN { exit !(t < g) }' || fail "stop took ${took} s, grace ${grace} s"
  check "exited with code 0 in ${took} s (grace period ${grace} s)"
  docker logs "$id" 2>&1 | tail -n 3 | sed 's/^/   log: /'
}

# ---- the metrics file: Prometheus scrapes /metrics

metrics() {
  FUSION_NAV_PROMETHEUS_PORT=$PROM_PORT compose_metrics up -d
  wait_healthy
  local i up=""
  for i in $(seq 1 60); do
    up=$(python3 - "$PROM_PORT" <<'EOF' 2>/dev/null || true
import json, sys, urllib.request
url = f"http://127.0.0.1:{sys.argv[1]}/api/v1/query?query=up%7Bjob%3D%22fusion-nav%22%7D"
result = json.load(urllib.request.urlopen(url, timeout=5))["data"]["result"]
print(result[0]["value"][1] if result else "")
EOF
)
    [ "$up" = 1 ] && break
    sleep 1
  done
  [ "$up" = 1 ] || fail "Prometheus does not see the fusion-nav target up (up='$up')"
  check "Prometheus scrapes fusion-nav:8080/metrics (up{job=\"fusion-nav\"} = 1 after ${i} s)"
  FUSION_NAV_PROMETHEUS_PORT=$PROM_PORT compose_metrics down -v
}

# ---- step 8: image size

image_size() {
  local bytes id needed glibc
  bytes=$(docker image inspect -f '{{.Size}}' "$APP_IMAGE")
  log "image $APP_IMAGE: $((bytes / 1000 / 1000)) MB ($bytes bytes)"
  docker history --format '   {{.Size}}\t{{.CreatedBy}}' "$APP_IMAGE" | cut -c1-110 | head -n 12
  # What the binary needs from the runtime base (what a distroless/cc base must have).
  id=$(docker create "$APP_IMAGE")
  docker cp -q "$id:/usr/local/bin/fusion-nav" "$WORK/fusion-nav" 2>/dev/null || docker cp "$id:/usr/local/bin/fusion-nav" "$WORK/fusion-nav" >/dev/null
  docker rm "$id" >/dev/null
  if command -v readelf >/dev/null; then
    needed=$(readelf -d "$WORK/fusion-nav" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p' | tr '\n' ' ')
    glibc=$(readelf -V "$WORK/fusion-nav" | grep -o 'GLIBC_[0-9.]*' | sort -uV | tail -n1)
    log "the binary ($(stat -c %s "$WORK/fusion-nav") bytes) needs: ${needed}(newest symbol version $glibc)"
  fi
}

export FUSION_NAV_PORT=$PORT
# The compose file asks for 65536 open files; an engine whose own hard limit is lower
# cannot grant it (the container does not start): ask for what the engine has.
engine_nofile() {
  local pid
  pid=$(pgrep -x dockerd | head -n1 || true)
  if [ -n "$pid" ]; then awk '/^Max open files/ { print $5 }' "/proc/$pid/limits"; else ulimit -Hn; fi
}
FUSION_NAV_API_TOKEN=$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')
export FUSION_NAV_API_TOKEN

step "1 dockerd and compose" start_dockerd
NOFILE=$(engine_nofile)
if [ "$NOFILE" != unlimited ] && [ "$NOFILE" -lt 65536 ]; then
  log "the engine's open-files hard limit is $NOFILE: FUSION_NAV_NOFILE=$NOFILE"
  export FUSION_NAV_NOFILE=$NOFILE
fi
step "2 stand-in base images" make_standins
step "3 compose up --build, healthy" compose_build_up
step "4 upload, plan, WebSocket session" exercise_api
step "5 down/up keeps the map, down -v deletes it" volume_persistence
step "7 non-root, read-only, limits" hardening
step "6 docker stop: 1001 within the grace period" graceful_stop
step "metrics file: Prometheus scrapes /metrics" metrics
step "8 image size" image_size
