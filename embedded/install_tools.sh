#!/usr/bin/env bash
# Installs the cross toolchain and the emulator of `make embedded` when they are missing:
# Debian packages gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-system-arm.
# Fails with a clear message (exit 2) if they cannot be installed; never skips.
set -euo pipefail

need=()
command -v arm-none-eabi-gcc >/dev/null 2>&1 || need+=(gcc-arm-none-eabi)
# newlib: the C and math libraries for the bare-metal target
if command -v arm-none-eabi-gcc >/dev/null 2>&1; then
    libm=$(arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 \
        -print-file-name=libm.a)
    [ -f "$libm" ] || need+=(libnewlib-arm-none-eabi)
else
    need+=(libnewlib-arm-none-eabi)
fi
command -v qemu-system-arm >/dev/null 2>&1 || need+=(qemu-system-arm)

if [ ${#need[@]} -eq 0 ]; then
    exit 0
fi
echo "embedded: installing ${need[*]} (Debian packages)"
if ! command -v apt-get >/dev/null 2>&1; then
    echo "embedded: error: ${need[*]} missing and there is no apt-get; install them" \
         "(a Cortex-M cross GCC with newlib, and QEMU's ARM system emulator) and rerun" >&2
    exit 2
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
        echo "embedded: error: ${need[*]} missing; not root and no sudo to install them:" \
             "apt-get install ${need[*]}" >&2
        exit 2
    fi
fi
export DEBIAN_FRONTEND=noninteractive
if ! { $SUDO apt-get update -q && \
       $SUDO apt-get install -y -q --no-install-recommends "${need[@]}"; }; then
    echo "embedded: error: could not install ${need[*]} with apt-get (see above)" >&2
    exit 2
fi
for tool in arm-none-eabi-gcc arm-none-eabi-size arm-none-eabi-nm qemu-system-arm; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "embedded: error: $tool still missing after installing ${need[*]}" >&2
        exit 2
    fi
done
