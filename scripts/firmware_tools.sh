#!/usr/bin/env bash
# The firmware's tools (firmware/README.md): a host C compiler and make (the core's host build,
# test/firmware/test_firmware_core.py), Debian's ARM cross compiler and C library, and QEMU to
# run the image (test/firmware/test_firmware_qemu.py).  Installs what is missing with
# apt-get, as root (run it with sudo otherwise).  Under CI=true a failure exits non-zero naming
# what is missing; elsewhere it says so and exits 0 (the firmware tests then skip, saying how).
#
#   sudo bash scripts/firmware_tools.sh
set -uo pipefail

say() { printf '[firmware_tools] %s\n' "$*"; }

# package: how to tell it is installed
have() {
  case "$1" in
    gcc) command -v cc >/dev/null ;;
    make) command -v make >/dev/null ;;
    gcc-arm-none-eabi) command -v arm-none-eabi-gcc >/dev/null ;;
    libnewlib-arm-none-eabi) dpkg -s libnewlib-arm-none-eabi >/dev/null 2>&1 \
      || [ -f /usr/lib/arm-none-eabi/newlib/libc.a ] ;;
    qemu-system-arm) command -v qemu-system-arm >/dev/null ;;
  esac
}

packages=(gcc make gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)
missing=()
for p in "${packages[@]}"; do have "$p" || missing+=("$p"); done
if [ ${#missing[@]} -eq 0 ]; then
  say "all present: ${packages[*]}"
  exit 0
fi

# shellcheck source=scripts/apt_packages.sh
source "$(dirname "${BASH_SOURCE[0]}")/apt_packages.sh"
apt_install firmware_tools.sh 'up to about 335 MB to fetch, 3.3 GB on disk' "${missing[@]}"

still=()
for p in "${packages[@]}"; do have "$p" || still+=("$p"); done
if [ ${#still[@]} -eq 0 ]; then
  say "installed: ${missing[*]}"
  exit 0
fi
if [ "${CI:-}" = true ]; then
  say "CI=true: still missing ${still[*]}; failing"
  exit 1
fi
say "still missing ${still[*]}: the firmware cannot be built and its tests will skip"
exit 0
