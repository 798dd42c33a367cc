#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs the Debian 12 packages ctfix needs, if any is missing. Sourced by demo.sh/test.sh;
# idempotent (does nothing when everything is installed).
set -euo pipefail

CTFIX_PACKAGES=(
    build-essential cmake ccache pkg-config
    libopenvdb-dev libopenvdb-tools python3-openvdb libtbb-dev libblosc-dev libboost-iostreams-dev
    libgdcm-dev libnifti2-dev libinsighttoolkit5-dev zlib1g-dev libisal-dev
    lib3mf-dev libzip-dev libassimp-dev libcgal-dev libcli11-dev nlohmann-json3-dev libpng-dev
    libcairo2-dev fonts-dejavu-core libjs-three libteem-dev
    libgtest-dev libgmock-dev libbenchmark-dev
    python3-numpy admesh clang libclang-rt-14-dev
    snakemake
)

ctfix_install_packages() {
    local missing=()
    local p
    for p in "$@"; do
        if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
            missing+=("$p")
        fi
    done
    if [ ${#missing[@]} -eq 0 ]; then
        return 0
    fi
    echo "ctfix: installing ${missing[*]}" >&2
    local sudo=""
    if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

ctfix_install_packages "${CTFIX_PACKAGES[@]}"
