#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds ctfix and runs the whole test suite (what CI runs through .ci/run).
# Installs missing Debian packages first. Idempotent.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
scripts/build.sh ci
ctest --test-dir build --output-on-failure -j "$(nproc)" --timeout 1500 "$@"
