#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Thread scaling of every stage of `ctfix extract` (issue 7: 2 threads ≥ 1.7× faster than 1 on
every parallel stage). Runs the same extract with --threads 1 and --threads N, interleaved
(1, N, 1, N, …) so that a noisy machine slows both sides alike, and prints per stage the median
time of each side and their ratio. Stages under --min-seconds (at N threads) are listed but not
judged: their ratio is noise. A measurement, not a test: the exit code is 0 whenever it ran.

Usage: thread_scaling.py [--ctfix build/bin/ctfix] [--volume FILE] [--threads N] [--pairs 3]
                         [--min-seconds 0.03] [--json FILE]
--volume defaults to the 512³ long-bone phantom in the benchmark cache (made if missing); its
picks, threshold and δ come from the phantom's .json (a volume of your own needs one too).
"""
import argparse
import json
import os
import statistics
import subprocess
import tempfile

ap = argparse.ArgumentParser()
ap.add_argument("--ctfix", default="build/bin/ctfix")
ap.add_argument("--cache", default=os.environ.get("CTFIX_BENCH_CACHE", "/tmp/ctfix-bench"))
ap.add_argument("--volume")
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--pairs", type=int, default=3)
ap.add_argument("--min-seconds", type=float, default=0.03)
ap.add_argument("--json")
args = ap.parse_args()
if args.threads < 2:
    ap.error("--threads must be at least 2 (it is compared with 1)")
if args.pairs < 1:
    ap.error("--pairs must be at least 1")

volume = args.volume
if not volume:
    os.makedirs(args.cache, exist_ok=True)
    volume = os.path.join(args.cache, "scaling-long-bone-512.nii")  # shared with scaling.py
    if not os.path.exists(volume) or not os.path.exists(volume + ".json"):
        subprocess.run([args.ctfix, "phantom", "--preset", "long-bone", "--size", "512,512,512", "--spacing", "0.5",
                        "--out", volume, "-q", "--force"], check=True)
if not os.path.exists(volume + ".json"):
    ap.error(f"--volume {volume}: needs {volume}.json with the suggested picks (as `ctfix phantom` writes)")
s = json.load(open(volume + ".json"))["suggested"]


def run(threads):
    with tempfile.TemporaryDirectory() as work:
        out = os.path.join(work, "x")
        subprocess.run([args.ctfix, "extract", "--ct", volume, "--threshold", str(s["threshold_hu"]),
                        "--hole-diameter", str(s["hole_diameter_mm"]),
                        "--start=" + ",".join(map(str, s["start_lps_mm"])),
                        "--end=" + ",".join(map(str, s["end_lps_mm"])), "--out", out, "-q",
                        "--threads", str(threads)], check=True, stdout=subprocess.DEVNULL)
        r = json.load(open(os.path.join(out, "report.json")))
    times = {st["stage"]: st["seconds"] for st in r["stages"]}
    times["(whole run, stages summed)"] = sum(times.values())
    return times


runs = {1: [], args.threads: []}
for _ in range(args.pairs):
    for t in (1, args.threads):
        runs[t].append(run(t))

stages = list(runs[1][0].keys())
rows = []
for name in stages:
    one = statistics.median(r[name] for r in runs[1])
    many = statistics.median(r[name] for r in runs[args.threads])
    ratio = one / many if many > 0 else float("inf")
    judged = many >= args.min_seconds
    rows.append({"stage": name, "seconds_1": one, f"seconds_{args.threads}": many, "ratio": ratio,
                 "judged": judged, "meets_1.7": (ratio >= 1.7) if judged else None})

print(f"{os.path.basename(volume)}: medians of {args.pairs} interleaved pairs, 1 vs {args.threads} threads")
print(f"{'stage':<28} {'1 thread':>9} {str(args.threads) + ' threads':>10} {'ratio':>7}")
for row in rows:
    mark = "" if not row["judged"] else ("  ok" if row["meets_1.7"] else "  < 1.7")
    print(f"{row['stage']:<28} {row['seconds_1']:>8.3f}s {row[f'seconds_{args.threads}']:>9.3f}s "
          f"{row['ratio']:>6.2f}×{mark}")
if args.json:
    with open(args.json, "w") as f:
        json.dump({"volume": volume, "threads": args.threads, "pairs": args.pairs, "stages": rows}, f, indent=1)
