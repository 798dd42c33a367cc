#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Configure and build with a CMake preset (default: release). Idempotent; used by the other
# scripts. Usage: scripts/build.sh [preset] [targets...]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
source scripts/deps.sh
# One build at a time on this machine (helpers, benchmarks and tests share two cores).
exec 9>"${TMPDIR:-/tmp}/ctfix-build.lock"
flock 9
preset="${1:-release}"
shift || true
cmake --preset "$preset" >/dev/null
dir="$(sed -n "/\"name\": \"$preset\"/,/binaryDir/ s/.*\"binaryDir\": \"\${sourceDir}\/\([^\"]*\)\".*/\1/p" CMakePresets.json)"
jobs="$(nproc)"
if [ $# -gt 0 ]; then
    cmake --build "${dir:-build}" -j "$jobs" --target "$@"
else
    cmake --build "${dir:-build}" -j "$jobs"
fi
