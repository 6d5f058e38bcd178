#!/usr/bin/env bash
# Installs what docker/test-compose.sh needs on a Debian machine, as root: the docker
# engine (docker.io), debootstrap, python3-venv, and compose v2. Debian 12's own
# docker-compose package is compose v1, which the compose files (top-level `name`) need v2
# for: when `docker compose` is missing, compose v2 is taken from Debian 13 (trixie)'s
# docker-compose package, a static binary that needs only libc6 >= 2.34, downloaded with
# apt through a private list (the system's sources are not changed) and installed with dpkg.
set -euo pipefail

export DEBIAN_FRONTEND=noninteractive
log() { printf '%s install-docker: %s\n' "$(date -u +%H:%M:%S)" "$*"; }

need=()
command -v dockerd >/dev/null || need+=(docker.io)
command -v debootstrap >/dev/null || need+=(debootstrap)
python3 -c 'import ensurepip, venv' 2>/dev/null || need+=(python3-venv)
if [ ${#need[@]} -gt 0 ]; then
  log "apt-get install ${need[*]}"
  apt-get update -qq
  apt-get install -y -qq "${need[@]}" >/dev/null
fi

if docker compose version >/dev/null 2>&1; then
  log "compose: $(docker compose version --short)"
  exit 0
fi

# The mirror the system already uses, from its deb822 or one-line sources.
mirror=$(grep -hs '^URIs:' /etc/apt/sources.list.d/*.sources | awk '{print $2}' | grep -v security | head -n1 || true)
if [ -z "$mirror" ]; then
  mirror=$(grep -hs '^deb ' /etc/apt/sources.list | awk '$2 !~ /security/ {print $2; exit}' || true)
fi
[ -n "$mirror" ] || { log "no Debian mirror found in the apt sources"; exit 1; }

dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/lists/partial" "$dir/archives/partial"
echo "deb [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] $mirror trixie main" >"$dir/sources.list"
apt_opts=(-o "Dir::Etc::SourceList=$dir/sources.list" -o Dir::Etc::SourceParts=/dev/null
  -o "Dir::State::Lists=$dir/lists" -o "Dir::Cache=$dir" -o "Dir::Cache::Archives=$dir/archives"
  -o APT::Sandbox::User=root)
log "compose v2: docker-compose from trixie"
apt-get "${apt_opts[@]}" update -qq
(cd "$dir" && apt-get "${apt_opts[@]}" download docker-compose >/dev/null)
dpkg -i "$dir"/docker-compose_*.deb >/dev/null
docker compose version >/dev/null 2>&1 || { log "docker compose still missing"; exit 1; }
log "compose: $(docker compose version --short)"
