#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Benchmarks in one run: engine_bench (Google Benchmark) and the peer tools on the same
# volumes and machine. Writes JSON into bench-results/ (tagged with commit, machine, date).
# Usage: scripts/bench.sh [--threads N] [--sizes "256 512"] [--no-full-body] [--peers-only]
#   --no-full-body  skip the peers on the 512 x 512 x 2000 full-body phantom (~8 min)
#   --peers-only    only the ctfix-vs-peers comparisons (no engine_bench, threads, scaling)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
threads="$(nproc)"
sizes="256 512"
full_body=1
peers_only=0
while [ $# -gt 0 ]; do
    case "$1" in
        --threads) threads="$2"; shift 2 ;;
        --sizes) sizes="$2"; shift 2 ;;
        --no-full-body) full_body=0; shift ;;
        --peers-only) peers_only=1; shift ;;
        *) echo "unknown option $1" >&2; exit 2 ;;
    esac
done
source scripts/deps.sh
ctfix_install_packages python3-vtk9 python3-scipy python3-numpy python3-matplotlib  # ITK: in scripts/deps.sh
# peer_itk_extract (the ITK peer) is not in the default build (EXCLUDE_FROM_ALL): named here.
scripts/build.sh release engine_bench ctfix peer_itk_extract >/dev/null
out="$here/bench-results"
mkdir -p "$out"
stamp="$(date -u +%Y-%m-%dT%H%M%SZ)"
commit="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
cache="${CTFIX_BENCH_CACHE:-/tmp/ctfix-bench}"
export CTFIX_BENCH_CACHE="$cache"
filter="$(echo "$sizes" | sed 's/ /|/g')"
if [ "$peers_only" = 0 ]; then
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
fi
# One volume: ctfix extract, then the scipy + VTK and ITK recipes (same threshold and hole
# diameter, from the phantom's .json), each with its wall time and peak RSS.
compare_peers() {  # volume label
    local vol="$1" label="$2" T D S E work ct_s ct_kb peer itk
    read -r T D S E < <(/usr/bin/python3 -c "import json;s=json.load(open('$vol.json'))['suggested'];f=lambda v:','.join(map(str,v));print(s['threshold_hu'],s['hole_diameter_mm'],f(s['start_lps_mm']),f(s['end_lps_mm']))")
    work="$(mktemp -d)"
    /usr/bin/time -f "%e %M" -o "$work/time" build/bin/ctfix extract --ct "$vol" --threshold "$T" \
        --hole-diameter "$D" --start="$S" --end="$E" --out "$work/x" -q --threads "$threads" >/dev/null
    read -r ct_s ct_kb < "$work/time"
    peer="$(/usr/bin/python3 scripts/peer_scipy_extract.py "$vol" "$T" "$D")"
    echo "$peer" > "$out/peer-extract-$label-$stamp.json"
    itk="$(build/bin/peer_itk_extract --threads "$threads" "$vol" "$T" "$D")"
    echo "$itk" > "$out/peer-itk-extract-$label-$stamp.json"
    /usr/bin/python3 - "$label" "$ct_s" "$ct_kb" "$peer" "$itk" <<'PY' | tee -a "$out/peers-$stamp.txt"
import json, sys
label, ct_s, ct_kb = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
peer, itk = json.loads(sys.argv[4]), json.loads(sys.argv[5])
print(f"extract {label}: ctfix {ct_s:.2f} s, {ct_kb / 1024:.0f} MiB; scipy+VTK {peer['total_s']:.2f} s, "
      f"{peer['peak_rss_mib']:.0f} MiB; ctfix is {peer['total_s'] / ct_s:.1f}x faster, "
      f"{peer['peak_rss_mib'] / (ct_kb / 1024):.1f}x less memory")
# ITK's total excludes meshing (ITK has no fast iso-surface): the speed ratio is a lower bound.
print(f"extract {label}: ctfix {ct_s:.2f} s, {ct_kb / 1024:.0f} MiB; ITK (no meshing, {itk['threads']} "
      f"threads) {itk['total_s']:.2f} s, {itk['peak_rss_mib']:.0f} MiB; ctfix is at least "
      f"{itk['total_s'] / ct_s:.1f}x faster, {itk['peak_rss_mib'] / (ct_kb / 1024):.1f}x less memory")
PY
    rm -rf "$work"
}
echo "== ctfix extract vs the scipy + VTK and ITK recipes (same volume, threshold and hole diameter)"
for n in $sizes; do
    vol="$cache/extract-$n.nii"
    [ -f "$vol" ] || build/bin/ctfix phantom --preset long-bone --size "$n,$n,$n" --spacing 0.5 --out "$vol" -q
    compare_peers "$vol" "$n^3"
done
if [ "$full_body" = 1 ]; then
    # 512 x 512 x 2000 (1 GiB dense int16); raw .nii, which the peers read (~2 min to generate,
    # then ~3 min and ~4 GiB per peer).
    vol="$cache/full-body.nii"
    [ -f "$vol" ] || build/bin/ctfix phantom --preset full-body --out "$vol" -q
    compare_peers "$vol" "full-body"
fi
echo "results: $out/*-$stamp.*"
if [ "$peers_only" = 1 ]; then exit 0; fi
echo "== threads: every stage of ctfix extract, 1 vs $threads threads (512³)"
if [ "$threads" -ge 2 ]; then
    /usr/bin/python3 scripts/thread_scaling.py --ctfix build/bin/ctfix --cache "$cache" --threads "$threads" \
        --json "$out/threads-$stamp.json" | tee -a "$out/peers-$stamp.txt"
fi
echo "== scaling: ctfix extract over volumes and fronts (plots into docs/)"
/usr/bin/python3 scripts/scaling.py --ctfix build/bin/ctfix --cache "$cache" --out "$here/docs" --threads "$threads" \
    | tee -a "$out/peers-$stamp.txt"
