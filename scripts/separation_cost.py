#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""What the one-bone check and the separation of a touching bone cost in `ctfix extract`
(issue 28: ≤ 15 % of extract on the 512³ phantom and on the full-body phantom). For each volume,
runs extract --repeats times and prints the medians of: the stages summed, the sections
("bone sections", both passes), and, where a bone was separated, the stages the separation
adds (the cut off, χ, B and the cut again, the second sections). A measurement, not a test: the
exit code is 0 whenever it ran.

Usage: separation_cost.py [--ctfix build/bin/ctfix] [--cache DIR] [--repeats 3] [--no-full-body]
The volumes (made in the cache if missing): the 512³ long-bone and touching-bones phantoms at
0.5 mm, the 512 × 512 × 2000 full-body phantom.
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
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument("--no-full-body", action="store_true")
args = ap.parse_args()
if args.repeats < 1:
    ap.error("--repeats must be at least 1")
os.makedirs(args.cache, exist_ok=True)

volumes = [("long-bone 512³", "separation-long-bone-512.nii", ["--preset", "long-bone", "--size", "512,512,512",
                                                                "--spacing", "0.5"]),
           ("touching-bones 512³", "separation-touching-bones-512.nii",
            ["--preset", "touching-bones", "--size", "512,512,512", "--spacing", "0.5"])]
if not args.no_full_body:
    volumes.append(("full-body 512×512×2000", "full-body.nii", ["--preset", "full-body"]))  # shared with bench.sh


def extract(volume):
    s = json.load(open(volume + ".json"))["suggested"]
    with tempfile.TemporaryDirectory() as work:
        out = os.path.join(work, "x")
        subprocess.run([args.ctfix, "extract", "--ct", volume, "--threshold", str(s["threshold_hu"]),
                        "--hole-diameter", str(s["hole_diameter_mm"]),
                        "--start=" + ",".join(map(repr, s["start_lps_mm"])),
                        "--end=" + ",".join(map(repr, s["end_lps_mm"])), "--out", out, "-q"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return json.load(open(os.path.join(out, "report.json")))


for label, name, options in volumes:
    volume = os.path.join(args.cache, name)
    if not os.path.exists(volume) or not os.path.exists(volume + ".json"):
        subprocess.run([args.ctfix, "phantom", *options, "--out", volume, "-q", "--force"], check=True,
                       stdout=subprocess.DEVNULL)
    total, sections, added, separated = [], [], [], False
    for _ in range(args.repeats):
        r = extract(volume)
        st = r["stages"]
        names = [x["stage"] for x in st]
        at = [i for i, n in enumerate(names) if n == "bone sections"]
        total.append(sum(x["seconds"] for x in st))
        sections.append(st[at[0]]["seconds"])
        # Between the first and the second sections: the separation and the cut made again.
        added.append(sum(x["seconds"] for x in st[at[0] + 1:at[-1] + 1]) if len(at) > 1 else 0.0)
        separated = r["bone_sections"]["separation"]["performed"]
    t, s1, a = statistics.median(total), statistics.median(sections), statistics.median(added)
    line = f"{label}: extract (stages summed) {t:.2f} s; sections {s1:.3f} s ({100 * s1 / t:.1f} %)"
    if separated:
        line += f"; separation and the cut again {a:.3f} s ({100 * a / t:.1f} %); together {100 * (s1 + a) / t:.1f} %"
    else:
        line += "; nothing separated"
    print(line + f" (medians of {args.repeats})", flush=True)
