#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Benchmarks in one run: engine_bench (Google Benchmark) and the peer tools on the same
# volumes and machine. Writes JSON into bench-results/ (tagged with commit, machine, date).
# Usage: scripts/bench.sh [--threads N] [--sizes "256 512"]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
threads="$(nproc)"
sizes="256 512"
while [ $# -gt 0 ]; do
    case "$1" in
        --threads) threads="$2"; shift 2 ;;
        --sizes) sizes="$2"; shift 2 ;;
        *) echo "unknown option $1" >&2; exit 2 ;;
    esac
done
source scripts/deps.sh
ctfix_install_packages python3-vtk9 python3-scipy python3-numpy
scripts/build.sh release engine_bench ctfix >/dev/null
out="$here/bench-results"
mkdir -p "$out"
stamp="$(date -u +%Y-%m-%dT%H%M%SZ)"
commit="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
cache="${CTFIX_BENCH_CACHE:-/tmp/ctfix-bench}"
export CTFIX_BENCH_CACHE="$cache"
filter="$(echo "$sizes" | sed 's/ /|/g')"
echo "== engine_bench (threads=$threads, sizes=$sizes)"
build/bin/engine_bench --threads "$threads" --benchmark_filter="/($filter)(/|$)" \
    --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
    --benchmark_context=commit="$commit" --benchmark_context=machine="$(hostname)" \
    --benchmark_out="$out/engine-$stamp.json" --benchmark_out_format=json
echo "== peers on the same volumes"
for n in $sizes; do
    vol="$cache/long-bone-$n.nii"
    [ -f "$vol" ] || { echo "missing $vol (engine_bench writes it)"; continue; }
    echo "flying edges $n^3: $(/usr/bin/python3 scripts/vtk_flying_edges.py "$vol" 775 5)" | tee -a "$out/peers-$stamp.txt"
done
echo "results: $out/*-$stamp.*"
