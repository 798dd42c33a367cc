#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""A/B of the level set's phases between engine_bench binaries, with 1 and N threads.

Runs BM_OuterFrontSparse/SIZE of each binary with --threads 1 and --threads N, interleaved
(binary A 1, A N, B 1, B N, …, repeated --rounds times) so that a noisy machine slows every
side alike; each process repeats the benchmark --repetitions times. Prints per phase (the
engine's own phase clock, `ms …` counters) and for the whole level set the median of each side
and the ratio 1 thread / N threads. A measurement, not a test: exit code 0 whenever it ran.

Usage: level_set_ab.py BIN [BIN …] [--size 512] [--rounds 3] [--repetitions 3] [--threads 2]
Copy build/bin/engine_bench aside (e.g. /tmp/bench_A) before a change, build, and compare
/tmp/bench_A build/bin/engine_bench.
"""
import argparse
import json
import statistics
import subprocess

ap = argparse.ArgumentParser()
ap.add_argument("bins", nargs="+")
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--repetitions", type=int, default=3)
ap.add_argument("--threads", type=int, default=2)
args = ap.parse_args()
if args.threads < 2:
    ap.error("--threads must be at least 2 (it is compared with 1)")
if args.rounds < 1 or args.repetitions < 1:
    ap.error("--rounds and --repetitions must be at least 1")

data = {}  # (binary, threads, phase) -> [ms]
for _ in range(args.rounds):
    for binary in args.bins:
        for threads in (1, args.threads):
            out = subprocess.run([binary, "--threads", str(threads), f"--benchmark_filter=BM_OuterFrontSparse/{args.size}/",
                                  f"--benchmark_repetitions={args.repetitions}", "--benchmark_format=json"],
                                 capture_output=True, text=True, check=True).stdout
            for b in json.loads(out)["benchmarks"]:
                if b.get("run_type") != "iteration":
                    continue
                for key, value in b.items():
                    if key.startswith("ms ") or key == "real_time":
                        data.setdefault((binary, threads, key), []).append(value)

phases = sorted({k[2] for k in data}, key=lambda p: (p == "real_time", p))
print(f"BM_OuterFrontSparse/{args.size}: medians of {args.rounds} interleaved rounds × {args.repetitions} "
      f"repetitions, 1 / {args.threads} threads [ms]")
print(f"{'phase':24}" + "".join(f"{b[-28:]:>30}" for b in args.bins))
for phase in phases:
    row = f"{'level set' if phase == 'real_time' else phase[3:]:24}"
    for binary in args.bins:
        one, many = data.get((binary, 1, phase)), data.get((binary, args.threads, phase))
        if not one or not many:
            row += f"{'—':>30}"
            continue
        a, c = statistics.median(one), statistics.median(many)
        row += f"{a:10.1f} /{c:8.1f} {a / c if c > 0 else float('inf'):6.2f}×   "
    print(row)
