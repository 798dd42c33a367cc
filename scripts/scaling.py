#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Scaling of `ctfix extract` (issue 7): per-stage time and peak memory for growing volumes, and
the level set's time against the size of its front at a fixed volume. Draws two PNG plots.

Cases (phantoms generated once into the cache folder):
  volumes: long-bone 256³ and 512³ (0.5 mm), full-body 512×512×1000 and 512×512×2000;
  growing front at a fixed 512³ volume: the picks moved towards their midpoint (distance ×0.25,
  ×0.5, ×1), so the region M, the sphere and the front grow while the volume stays the same.
Usage: scaling.py [--ctfix build/bin/ctfix] [--cache DIR] [--out docs] [--threads N] [--quick]
(--quick: only 256³ and 512³, for a trial run.)
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--ctfix", default="build/bin/ctfix")
ap.add_argument("--cache", default=os.environ.get("CTFIX_BENCH_CACHE", "/tmp/ctfix-bench"))
ap.add_argument("--out", default="docs")
ap.add_argument("--threads", type=int, default=os.cpu_count())
ap.add_argument("--quick", action="store_true")
args = ap.parse_args()
os.makedirs(args.cache, exist_ok=True)


def phantom(name, extra):
    path = os.path.join(args.cache, name)
    if not os.path.exists(path) or not os.path.exists(path + ".json"):
        subprocess.run([args.ctfix, "phantom", *extra, "--out", path, "-q", "--force"], check=True)
    return path


def suggested(path):
    s = json.load(open(path + ".json"))["suggested"]
    return s["threshold_hu"], s["hole_diameter_mm"], s["start_lps_mm"], s["end_lps_mm"]


def extract(path, start=None, end=None):
    t, d, s, e = suggested(path)
    s, e = start or s, end or e
    with tempfile.TemporaryDirectory() as work:
        out = os.path.join(work, "x")
        timing = os.path.join(work, "time")
        cmd = ["/usr/bin/time", "-f", "%e %M", "-o", timing, args.ctfix, "extract", "--ct", path,
               "--threshold", str(t), "--hole-diameter", str(d), "--start=" + ",".join(map(str, s)),
               "--end=" + ",".join(map(str, e)), "--out", out, "-q", "--threads", str(args.threads)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall, kb = open(timing).read().split()
        r = json.load(open(os.path.join(out, "report.json")))
    ls = r["level_set"]
    col = ls["history_columns"].index("front")
    front_steps = sum(row[col] for row in ls["history"])
    return {"wall_s": float(wall), "peak_mib": int(kb) / 1024.0,
            "stages": {st["stage"]: st["seconds"] for st in r["stages"]},
            "steps": r["level_set"]["iterations"], "front_point_steps": front_steps,
            "triangles": r["outer_surface"]["triangles"]}


volumes = [("256³", "scaling-long-bone-256.nii", ["--preset", "long-bone", "--size", "256,256,256", "--spacing", "0.5"], 256**3),
           ("512³", "scaling-long-bone-512.nii", ["--preset", "long-bone", "--size", "512,512,512", "--spacing", "0.5"], 512**3)]
if not args.quick:
    volumes += [("512²×1000", "scaling-full-body-1000.nii.gz", ["--preset", "full-body", "--size", "512,512,1000"], 512 * 512 * 1000),
                ("512²×2000", "scaling-full-body-2000.nii.gz", ["--preset", "full-body"], 512 * 512 * 2000)]
results = {"threads": args.threads, "volumes": [], "front": []}
for label, name, extra, voxels in volumes:
    path = phantom(name, extra)
    r = extract(path)
    r.update(label=label, voxels=voxels)
    results["volumes"].append(r)
    print(f"{label}: {r['wall_s']:.2f} s, {r['peak_mib']:.0f} MiB, level set {r['stages'].get('level set', 0):.2f} s",
          flush=True)

# Growing front at a fixed volume: the 512³ long bone, picks moved towards their midpoint.
path = phantom("scaling-long-bone-512.nii", volumes[1][2])
_, _, s, e = suggested(path)
mid = [(a + b) / 2 for a, b in zip(s, e)]
for f in (0.25, 0.5, 1.0):
    ps = [m + (a - m) * f for a, m in zip(s, mid)]
    pe = [m + (b - m) * f for b, m in zip(e, mid)]
    r = extract(path, ps, pe)
    r.update(label=f"512³, picks ×{f}", factor=f)
    results["front"].append(r)
    print(f"512³ picks x{f}: level set {r['stages'].get('level set', 0):.2f} s, "
          f"{r['front_point_steps']} front point-steps", flush=True)

os.makedirs(args.out, exist_ok=True)
json.dump(results, open(os.path.join(args.out, "scaling.json"), "w"), indent=1)

# Plot 1: stage times (stacked) and peak memory per volume.
order = ["load", "level set", "write"]
fig, ax = plt.subplots(figsize=(8, 4.5))
labels = [v["label"] for v in results["volumes"]]
bottom = [0.0] * len(labels)
groups = {"load": ["load"], "level set": ["level set"], "write (STL, PLY, stages.vdb, previews)": ["write"]}
other = lambda st: sum(v for k, v in st.items() if k not in ("load", "level set", "write"))  # noqa: E731
colours = ["#4c72b0", "#dd8452", "#55a868", "#8172b3"]
for (name, keys), colour in zip(list(groups.items()) + [("all other stages", None)], colours):
    vals = [sum(v["stages"].get(k, 0.0) for k in keys) if keys else other(v["stages"]) for v in results["volumes"]]
    ax.bar(labels, vals, bottom=bottom, label=name, color=colour)
    bottom = [b + x for b, x in zip(bottom, vals)]
ax.set_ylabel("wall time per stage [s]")
ax.set_title(f"ctfix extract: time and peak memory by volume ({args.threads} threads)")
ax2 = ax.twinx()
ax2.plot(labels, [v["peak_mib"] for v in results["volumes"]], "ko-", label="peak RSS")
ax2.plot(labels, [v["voxels"] * 2 / 2**20 for v in results["volumes"]], "k--", alpha=0.5, label="dense int16 size")
ax2.set_ylabel("MiB")
h1, l1 = ax.get_legend_handles_labels()
h2, l2 = ax2.get_legend_handles_labels()
ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(args.out, "scaling-volume.png"), dpi=110)

# Plot 2: level-set time against the front (point-steps), all runs.
fig, ax = plt.subplots(figsize=(6.5, 4.5))
for group, marker in (("volumes", "o"), ("front", "s")):
    xs = [v["front_point_steps"] / 1e6 for v in results[group] if v["front_point_steps"]]
    ys = [v["stages"].get("level set", 0.0) for v in results[group] if v["front_point_steps"]]
    ax.plot(xs, ys, marker, label="growing volume" if group == "volumes" else "fixed 512³, growing front")
    for v, x, y in zip([v for v in results[group] if v["front_point_steps"]], xs, ys):
        ax.annotate(v["label"], (x, y), fontsize=7, xytext=(4, 4), textcoords="offset points")
ax.set_xlabel("front point-steps (Σ over steps of |Z|), millions")
ax.set_ylabel("level set wall time [s]")
ax.set_title("The level set's cost follows the front, not the volume")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(args.out, "scaling-front.png"), dpi=110)
print("wrote", os.path.join(args.out, "scaling-volume.png"), os.path.join(args.out, "scaling-front.png"),
      os.path.join(args.out, "scaling.json"))
