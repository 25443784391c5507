#!/usr/bin/env bash
# Install the Debian packages the vcan test suite needs (User-Mode Linux with its CAN modules,
# kmod for insmod, iproute2 for ip, a C compiler for the UML ptrace shim), if they are missing.
set -euo pipefail
need=()
command -v linux.uml >/dev/null 2>&1 || need+=(user-mode-linux)
command -v insmod >/dev/null 2>&1 || [ -x /sbin/insmod ] || need+=(kmod)
command -v ip >/dev/null 2>&1 || [ -x /sbin/ip ] || need+=(iproute2)
command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || need+=(gcc libc6-dev)
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -eq 0 ]; then SUDO=; elif command -v sudo >/dev/null 2>&1; then SUDO=sudo; else
  echo "system-deps: need root (or sudo) to install: ${need[*]}" >&2
  exit 2
fi
echo "system-deps: installing ${need[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq "${need[@]}" >/dev/null
