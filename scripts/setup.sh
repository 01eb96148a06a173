#!/usr/bin/env bash
# One-command setup: system Vulkan (Mesa lavapipe >= 24) + .venv with the project (editable, dev extras).
# Idempotent: a second run only checks and returns.
set -euo pipefail
cd "$(dirname "$0")/.."
STAMP=.venv/.stowbot-setup

say() { printf '[setup] %s\n' "$*"; }

have_vulkan() {
  # lavapipe from Mesa >= 24 (or any GPU ICD) is what SAPIEN 3 needs.
  local v
  v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)
  [ -n "$v" ] && dpkg --compare-versions "$v" ge 24 && dpkg-query -W libvulkan1 >/dev/null 2>&1
}

install_vulkan_debian() {
  local src_file uris
  if [ "$(id -u)" != 0 ]; then
    say "ERROR: need root to install mesa-vulkan-drivers (>= 24) and libvulkan1 from bookworm-backports."
    say "       Run as root, or install a Vulkan driver yourself (Mesa >= 24 lavapipe or a GPU driver)."
    exit 1
  fi
  if ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
    # Reuse the URIs of the machine's own Debian source; no host name is written in this repo.
    uris=""
    for src_file in /etc/apt/sources.list.d/*.sources; do
      [ -f "$src_file" ] || continue
      uris=$(awk '/^URIs:/{u=$2} /^Suites:/{ if ($0 ~ /bookworm( |$)/ && u !~ /security/) {print u; exit} }' "$src_file")
      [ -n "$uris" ] && break
    done
    if [ -z "$uris" ] && [ -f /etc/apt/sources.list ]; then
      uris=$(awk '$1=="deb" && $3=="bookworm" {print $2; exit}' /etc/apt/sources.list)
    fi
    if [ -z "$uris" ]; then
      say "ERROR: found no Debian 'bookworm' apt source to derive a bookworm-backports entry from."
      exit 1
    fi
    say "adding bookworm-backports (from $uris)"
    cat > /etc/apt/sources.list.d/stowbot-backports.sources <<SRC
Types: deb
URIs: $uris
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
  fi
  say "apt-get update"
  apt-get update -qq
  say "installing mesa-vulkan-drivers libvulkan1 from bookworm-backports"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
}

# --- system packages -------------------------------------------------------
if ! have_vulkan; then
  if [ -f /etc/debian_version ] && grep -q '^12' /etc/debian_version; then
    install_vulkan_debian
  else
    say "ERROR: this is not Debian 12. Install a Vulkan loader (libvulkan1) and a Vulkan driver:"
    say "       Mesa >= 24 lavapipe (software) or your GPU's Vulkan driver, then re-run."
    exit 1
  fi
fi

# --- python environment ----------------------------------------------------
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
"$PY" -c 'import sys; sys.exit(0 if sys.version_info[:2]==(3,11) else 1)' || {
  say "ERROR: Python 3.11 is required (found $("$PY" --version 2>&1))."; exit 1; }

if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$(sha256sum pyproject.toml | cut -d' ' -f1)" ]; then
  say "environment up to date (.venv)"
  exit 0
fi
[ -x .venv/bin/python ] || { say "creating .venv"; "$PY" -m venv .venv; }
say "installing stowbot and its dependencies into .venv (first time: a few minutes)"
.venv/bin/python -m pip install -q --upgrade pip setuptools wheel
.venv/bin/python -m pip install -q -e '.[dev]'
sha256sum pyproject.toml | cut -d' ' -f1 > "$STAMP"
say "done"
