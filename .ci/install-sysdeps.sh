#!/usr/bin/env bash
# Installs the Debian packages the firmware build and the simavr tests need, only when missing:
#   gcc-avr avr-libc binutils-avr  firmware (avr-gcc, avr-objcopy, avr-size)
#   simavr libsimavr-dev libelf-dev the simulator library and headers for device/sim
#   gcc make libc6-dev pkg-config   the host build (harness; firmware C compiled for unit tests)
# Without apt-get (not Debian) it only reports what is missing.
set -euo pipefail
pkgs=(gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev pkg-config gcc make libc6-dev)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "install-sysdeps: no apt-get here; please install: ${missing[*]}" >&2
    exit 1
  fi
  echo "installing: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
