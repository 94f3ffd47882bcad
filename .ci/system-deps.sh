#!/usr/bin/env bash
# Debian packages the tests use: ngspice (+ libngspice0) for the SPICE cross-check and
# the ngspice device, the ARM toolchain and QEMU for the firmware. Installs only what
# is missing, and only as root; otherwise says which tests will skip.
set -u
need=()
command -v ngspice >/dev/null || need+=(ngspice)
ldconfig -p 2>/dev/null | grep -q libngspice.so || need+=(libngspice0)
command -v arm-none-eabi-gcc >/dev/null || need+=(gcc-arm-none-eabi)
[ -d /usr/lib/arm-none-eabi/newlib ] || need+=(libnewlib-arm-none-eabi)
command -v qemu-system-arm >/dev/null || need+=(qemu-system-arm)
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null; then
  echo "system-deps: missing ${need[*]} (not root or no apt): the tests needing them will skip" >&2
  exit 0
fi
echo "system-deps: installing ${need[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq && apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
