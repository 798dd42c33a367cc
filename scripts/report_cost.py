#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""What report.html and the framed previews cost in `ctfix extract` (target: the page adds
≤ 0.2 s on the 512³ phantom, and nothing with --no-preview). Runs `ctfix extract` on the 512³
long-bone phantom at 0.5 mm with each binary given, interleaved (one run of each per round), with
all outputs and with --no-preview, and prints medians of: the run's wall time, the stages
summed, the stage "write", the stage "report page" (binaries that have it) and report.html's size. A measurement,
not a test: the exit code is 0 whenever it ran.

Usage: report_cost.py [--ctfix NAME=PATH ...] [--cache DIR] [--rounds 5] [--size 512]
(default --ctfix now=build/bin/ctfix; give e.g. --ctfix before=/tmp/old/build/bin/ctfix too).
"""
import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

ap = argparse.ArgumentParser()
ap.add_argument("--ctfix", action="append", help="NAME=PATH of a ctfix binary (repeatable)")
ap.add_argument("--cache", default=os.environ.get("CTFIX_BENCH_CACHE", "/tmp/ctfix-bench"))
ap.add_argument("--rounds", type=int, default=5)
ap.add_argument("--size", type=int, default=512)
args = ap.parse_args()
binaries = [tuple(b.split("=", 1)) for b in (args.ctfix or ["now=build/bin/ctfix"])]
if args.rounds < 1:
    ap.error("--rounds must be at least 1")
os.makedirs(args.cache, exist_ok=True)
n = args.size
volume = os.path.join(args.cache, "separation-long-bone-%d.nii" % n)  # shared with separation_cost.py
if not os.path.exists(volume) or not os.path.exists(volume + ".json"):
    subprocess.run([binaries[0][1], "phantom", "--preset", "long-bone", "--size", "%d,%d,%d" % (n, n, n),
                    "--spacing", "0.5", "--out", volume, "-q", "--force"], check=True, stdout=subprocess.DEVNULL)
s = json.load(open(volume + ".json"))["suggested"]
base = ["extract", "--ct", volume, "--threshold", str(s["threshold_hu"]), "--hole-diameter", str(s["hole_diameter_mm"]),
        "--start=" + ",".join(map(repr, s["start_lps_mm"])), "--end=" + ",".join(map(repr, s["end_lps_mm"])), "-q"]
modes = [("all outputs", []), ("--no-preview", ["--no-preview"])]
results = {(b, m): [] for b, _ in binaries for m, _ in modes}
for _ in range(args.rounds):
    for mode, extra in modes:
        for name, path in binaries:
            with tempfile.TemporaryDirectory() as work:
                out = os.path.join(work, "x")
                t0 = time.monotonic()
                subprocess.run([path] + base + extra + ["--out", out], check=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
                wall = time.monotonic() - t0
                r = json.load(open(os.path.join(out, "report.json")))
                stage = {x["stage"]: x["seconds"] for x in r["stages"]}
                html = os.path.join(out, "report.html")
                results[(name, mode)].append((wall, stage.get("write", 0.0), stage.get("report page"),
                                              os.path.getsize(html) if os.path.exists(html) else None,
                                              sum(stage.values())))

print("%d³ long bone, %d rounds, medians" % (n, args.rounds))
print("| binary | outputs | wall | stages summed | stage write | stage report page | report.html |")
print("|---|---|---|---|---|---|---|")
for name, _ in binaries:
    for mode, _ in modes:
        rows = results[(name, mode)]
        med = lambda i: statistics.median(r[i] for r in rows)
        page = [r[2] for r in rows if r[2] is not None]
        size = [r[3] for r in rows if r[3] is not None]
        print("| %s | %s | %.3f s | %.3f s | %.3f s | %s | %s |" % (
            name, mode, med(0), med(4), med(1), "%.3f s" % statistics.median(page) if page else "—",
            "%.2f MB" % (statistics.median(size) / 1e6) if size else "—"))
