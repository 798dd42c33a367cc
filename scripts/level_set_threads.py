#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Thread scaling of the level set (issues 4, 7: 2 threads ≥ 1.7× faster than 1), read against
the machine's own ceiling measured in the same run. Runs build/bin/engine_bench with --threads 1
and --threads N, interleaved (1, N, 1, N, …) so that a noisy machine slows both sides alike;
each process repeats every benchmark --repetitions times. Prints per benchmark the median and
the minimum of each side and their ratios, and the range and median of the rounds' own ratios
(each round's 1-thread median over its N-thread median). A measurement, not a test: exit code 0 whenever it ran.

Usage: level_set_threads.py [--bench build/bin/engine_bench] [--sizes 256 512] [--rounds 3]
                            [--repetitions 3] [--threads 2] [--json FILE]
"""
import argparse
import json
import statistics
import subprocess

ap = argparse.ArgumentParser()
ap.add_argument("--bench", default="build/bin/engine_bench")
ap.add_argument("--sizes", nargs="*", type=int, default=[256, 512])
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--repetitions", type=int, default=3)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--json")
args = ap.parse_args()
if args.threads < 2:
    ap.error("--threads must be at least 2 (it is compared with 1)")
if args.rounds < 1 or args.repetitions < 1:
    ap.error("--rounds and --repetitions must be at least 1")

names = [f"BM_OuterFrontSparse/{n}/" for n in args.sizes]
names += ["BM_MachineCeilingThroughput", "BM_MachineCeilingStream", "BM_MachineCeilingShortLoops",
          "BM_MachineCeilingPingPong"]  # ping-pong: always 2 threads; its time is 100 000 round trips
pattern = "|".join(names)
times = {}  # (benchmark, threads) -> [ms]
rounds = {}  # (benchmark, threads) -> [median of each round, ms]
for _ in range(args.rounds):
    for threads in (1, args.threads):
        out = subprocess.run([args.bench, "--threads", str(threads), f"--benchmark_filter={pattern}",
                              f"--benchmark_repetitions={args.repetitions}", "--benchmark_format=json"],
                             check=True, capture_output=True, text=True).stdout
        this = {}
        for b in json.loads(out)["benchmarks"]:
            if b.get("run_type") != "iteration":
                continue
            scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
            name = b["run_name"].split("/real_time")[0].split("/manual_time")[0]
            this.setdefault(name, []).append(b["real_time"] * scale)
        for name, ms in this.items():
            times.setdefault((name, threads), []).extend(ms)
            rounds.setdefault((name, threads), []).append(statistics.median(ms))

rows = []
print(f"medians (minima) of {args.rounds} interleaved rounds × {args.repetitions} repetitions, "
      f"1 vs {args.threads} threads [ms]")
print(f"{'benchmark':34} {'1 thread':>16} {f'{args.threads} threads':>16} {'ratio':>14} {'per round':>24}")
for name in sorted({k[0] for k in times}, key=lambda n: (not n.startswith("BM_Outer"), n)):
    one, many = times.get((name, 1), []), times.get((name, args.threads), [])
    if not one or not many:
        continue
    m1, mn = statistics.median(one), statistics.median(many)
    # Each round's 1-thread median over its N-thread median: the pairs the interleaving makes.
    per_round = sorted(a / b for a, b in zip(rounds[(name, 1)], rounds[(name, args.threads)]))
    rows.append({"benchmark": name, "threads": args.threads, "one": one, "many": many,
                 "median_ratio": m1 / mn, "min_ratio": min(one) / min(many), "round_ratios": per_round})
    print(f"{name:34} {m1:8.1f} ({min(one):6.1f}) {mn:8.1f} ({min(many):6.1f}) "
          f"{m1 / mn:5.2f}× ({min(one) / min(many):4.2f}×) {per_round[0]:.2f}–{per_round[-1]:.2f}×, "
          f"median {statistics.median(per_round):.2f}×")
if args.json:
    with open(args.json, "w") as f:
        json.dump(rows, f, indent=1)
