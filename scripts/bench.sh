#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Benchmarks in one run: engine_bench (Google Benchmark) and the peer tools on the same
# volumes and machine. Writes JSON into bench-results/ (tagged with commit, machine, date).
# Usage: scripts/bench.sh [--threads N] [--sizes "256 512"] [--no-full-body] [--peers-only] [--peer-runs N]
#                         [--spacing MM]
#   --no-full-body  skip the peers on the 512 x 512 x 2000 full-body phantom (~8 min)
#   --peers-only    only the ctfix-vs-peers comparisons (no engine_bench, threads, scaling)
#   --peer-runs N   run each side of those comparisons N times, interleaved, and take medians (1)
#   --spacing MM    voxel size of the long-bone phantoms the peers are compared on (0.5; the bone
#                   keeps its millimetre size, so finer voxels give a larger front)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
threads="$(nproc)"
sizes="256 512"
full_body=1
peers_only=0
peer_runs=1
spacing=0.5
while [ $# -gt 0 ]; do
    case "$1" in
        --threads) threads="$2"; shift 2 ;;
        --sizes) sizes="$2"; shift 2 ;;
        --no-full-body) full_body=0; shift ;;
        --peers-only) peers_only=1; shift ;;
        --spacing) spacing="$2"; shift 2 ;;
        --peer-runs) peer_runs="$2"; shift 2
            [[ "$peer_runs" =~ ^[1-9][0-9]*$ ]] || { echo "--peer-runs needs a positive whole number, got '$peer_runs'" >&2; exit 2; } ;;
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
# One volume: ctfix extract (all outputs, and R only), then the scipy + VTK and ITK recipes (same
# threshold and hole diameter, from the phantom's .json), interleaved, $peer_runs times; medians.
# Every run is a process timed the same way, by /usr/bin/time (wall from start to exit, peak
# RSS), so the peers' interpreter start-up and imports count as ctfix's start-up does; the scipy
# recipe writes its surface as binary STL, as ctfix does. The peers' own in-process totals
# (file read to mesh) are kept too, one JSON object per run and line (.jsonl). The volume is
# read once first, so every run finds it in the page cache.
compare_peers() {  # volume label
    local vol="$1" label="$2" T D S E work peer itk
    read -r T D S E < <(/usr/bin/python3 -c "import json;s=json.load(open('$vol.json'))['suggested'];f=lambda v:','.join(map(str,v));print(s['threshold_hu'],s['hole_diameter_mm'],f(s['start_lps_mm']),f(s['end_lps_mm']))")
    local extract=(--ct "$vol" --threshold "$T" --hole-diameter "$D" --start="$S" --end="$E" -q --threads "$threads")
    work="$(mktemp -d)"
    cat "$vol" > /dev/null
    timed() {  # name command… → appends "name seconds KiB" to $work/runs
        local name="$1"; shift
        /usr/bin/time -f "$name %e %M" -a -o "$work/runs" "$@"
    }
    for ((run = 0; run < peer_runs; run++)); do
        rm -rf "$work/x" "$work/r"
        timed all build/bin/ctfix extract "${extract[@]}" --out "$work/x" >/dev/null
        timed r_only build/bin/ctfix extract "${extract[@]}" --out "$work/r" --no-stages --no-preview >/dev/null
        peer="$(timed scipy /usr/bin/python3 scripts/peer_scipy_extract.py "$vol" "$T" "$D" "$work/peer.stl")"
        echo "$peer" >> "$out/peer-extract-$label-$stamp.jsonl"
        itk="$(timed itk build/bin/peer_itk_extract --threads "$threads" "$vol" "$T" "$D")"
        echo "$itk" >> "$out/peer-itk-extract-$label-$stamp.jsonl"
    done
    /usr/bin/python3 - "$label" "$work/runs" "$out/peer-extract-$label-$stamp.jsonl" \
        "$out/peer-itk-extract-$label-$stamp.jsonl" <<'PY' | tee -a "$out/peers-$stamp.txt"
import json, statistics, sys
label = sys.argv[1]
runs = {}
for line in open(sys.argv[2]):
    name, s, kib = line.split()
    runs.setdefault(name, []).append((float(s), float(kib) / 1024))
def med(name, i):
    return statistics.median(r[i] for r in runs[name])
peer = [json.loads(l)["total_s"] for l in open(sys.argv[3])]
itk = [json.loads(l) for l in open(sys.argv[4])]
n = len(runs["all"])
ct_s, ct_mib, r_s, r_mib = med("all", 0), med("all", 1), med("r_only", 0), med("r_only", 1)
p_s, p_mib, i_s, i_mib = med("scipy", 0), med("scipy", 1), med("itk", 0), med("itk", 1)
each = lambda name: "/".join(f"{r[0]:.2f}" for r in runs[name])
print(f"extract {label} (median of {n}): ctfix {ct_s:.2f} s ({each('all')}), {ct_mib:.0f} MiB (all outputs); "
      f"{r_s:.2f} s ({each('r_only')}), {r_mib:.0f} MiB (R only: --no-stages --no-preview)")
print(f"extract {label}: scipy+VTK {p_s:.2f} s ({each('scipy')}), {p_mib:.0f} MiB (in-process "
      f"{statistics.median(peer):.2f} s); ctfix is {p_s / r_s:.1f}x faster (R only), {p_s / ct_s:.1f}x (all "
      f"outputs), {p_mib / r_mib:.1f}x less memory")
# ITK's run excludes meshing (ITK has no fast iso-surface): the speed ratios are lower bounds.
print(f"extract {label}: ITK (no meshing, {itk[0]['threads']} threads) {i_s:.2f} s ({each('itk')}), {i_mib:.0f} MiB "
      f"(in-process {statistics.median(r['total_s'] for r in itk):.2f} s); ctfix is at least {i_s / r_s:.1f}x "
      f"faster (R only), {i_s / ct_s:.1f}x (all outputs), {i_mib / r_mib:.1f}x less memory")
PY
    rm -rf "$work"
}
echo "== ctfix extract vs the scipy + VTK and ITK recipes (same volume, threshold and hole diameter)"
for n in $sizes; do
    if [ "$spacing" = 0.5 ]; then vol="$cache/extract-$n.nii"; label="$n^3"; else vol="$cache/extract-$n-$spacing.nii"; label="$n^3 at $spacing mm"; fi
    [ -f "$vol" ] || build/bin/ctfix phantom --preset long-bone --size "$n,$n,$n" --spacing "$spacing" --out "$vol" -q
    compare_peers "$vol" "$label"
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
    echo "== threads: the level set, 1 vs $threads threads, next to the machine's ceilings"
    /usr/bin/python3 scripts/level_set_threads.py --bench build/bin/engine_bench --threads "$threads" \
        --json "$out/level-set-threads-$stamp.json" | tee -a "$out/peers-$stamp.txt"
fi
echo "== scaling: ctfix extract over volumes and fronts (plots into docs/)"
/usr/bin/python3 scripts/scaling.py --ctfix build/bin/ctfix --cache "$cache" --out "$here/docs" --threads "$threads" \
    | tee -a "$out/peers-$stamp.txt"
