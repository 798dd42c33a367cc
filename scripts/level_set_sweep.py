#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""The level-set sweep: every case of testing_support::fullSweep() (voxel size 0.25–1.0 mm every
0.05, cortex 1.5–4.2 mm, foramina 1.0–1.5 mm, δ = 2.5 mm, seeds 1–3, point and box sampling, and
the long-bone preset scaled to keep its millimetre geometry), each judged against the phantom's
ground truth (tests/support/level_set_case.h). Runs build/bin/level_set_sweep in --jobs shards of
one thread each, writes the rows as TSV, a Markdown summary and a plot of steps and level-set
time against voxel size. Exit code 1 if any case fails a property.

Usage: level_set_sweep.py [--bin build/bin/level_set_sweep] [--jobs 2] [--filter TEXT]
                          [--tsv docs/level-set-sweep.tsv] [--markdown docs/level-set-sweep.md]
                          [--plot docs/images/level-set-sweep.png] [--budget-minutes 45]
                          [--from-tsv FILE]   (re-render the Markdown and plot from a TSV)
"""
import argparse
import csv
import datetime
import os
import platform
import subprocess
import sys
import time

ap = argparse.ArgumentParser()
ap.add_argument("--bin", default="build/bin/level_set_sweep")
ap.add_argument("--jobs", type=int, default=2)
ap.add_argument("--filter", default="")
ap.add_argument("--tsv", default="docs/level-set-sweep.tsv")
ap.add_argument("--markdown", default="docs/level-set-sweep.md")
ap.add_argument("--plot", default="docs/images/level-set-sweep.png")
ap.add_argument("--budget-minutes", type=float, default=45.0,
                help="stop the shards after this long (the rows so far are kept)")
ap.add_argument("--from-tsv", help="re-render the Markdown and the plot from this TSV instead of running")
args = ap.parse_args()

start = time.time()
header = None
rows = []
timed_out = False
if args.from_tsv:
    with open(args.from_tsv) as f:
        reader = csv.DictReader(f, delimiter="\t")
        header = reader.fieldnames
        rows = [dict(r) for r in reader]
    minutes = float("nan")
else:
    procs = []
    for i in range(args.jobs):
        cmd = [args.bin, "--shard", f"{i}/{args.jobs}", "--threads", "1"]
        if args.filter:
            cmd += ["--filter", args.filter]
        procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True))
    outputs = []
    for p in procs:
        try:
            remaining = max(1.0, args.budget_minutes * 60 - (time.time() - start))
            out, _ = p.communicate(timeout=remaining)
        except subprocess.TimeoutExpired:
            timed_out = True
            p.kill()
            out, _ = p.communicate()
        outputs.append(out)
    minutes = (time.time() - start) / 60
    for out in outputs:
        lines = out.splitlines()
        if not lines:
            continue
        header = lines[0].split("\t")
        for line in lines[1:]:
            f = line.split("\t")
            if len(f) == len(header):
                rows.append(dict(zip(header, f)))
            else:
                rows.append({"case": f[0], "failures": " ".join(f[1:])})
rows.sort(key=lambda r: (r.get("family", ""), float(r.get("voxel_mm", 0) or 0), r["case"]))
os.makedirs(os.path.dirname(args.tsv) or ".", exist_ok=True)
with open(args.tsv if not args.from_tsv else os.devnull, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=header or ["case", "failures"], delimiter="\t", extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)

failed = [r for r in rows if r.get("failures")]
complete = [r for r in rows if "steps" in r]


machine = f"{platform.node()} ({os.cpu_count()} CPUs)"
with open(args.markdown, "w") as md:
    md.write("# Level-set sweep\n\n")
    md.write("Every case of `testing_support::fullSweep()` (`tests/support/level_set_case.cpp`), judged against the "
             "phantom's ground truth: the canal between the planes stays inside φ < 0, no final front point on the "
             "canal wall, no `front_leak`, converged within 1.5 × (landing distance/γ + τ_max) steps, and R one "
             "tube on the outer wall (mean ≤ 0.25 voxel, p99 ≤ 0.6 voxel, ≥ 99 % of the wall covered, no vertex "
             "on the canal) whose boundary lies on the cutting planes (within 0.01 mm) and whose triangles meet only in what they share.\n\n")
    if args.from_tsv:
        md.write(f"Rendered from `{args.from_tsv}` (`scripts/level_set_sweep.py --from-tsv`); its rows come from "
                 f"`/usr/bin/python3 scripts/level_set_sweep.py --jobs {args.jobs}`.\n\n")
    else:
        md.write(f"Command: `/usr/bin/python3 scripts/level_set_sweep.py --jobs {args.jobs}` "
                 f"({datetime.date.today().isoformat()}, {machine}, {minutes:.1f} min"
                 f"{', stopped at the budget' if timed_out else ''}).\n\n")
    md.write(f"**{len(rows)} cases, {len(failed)} failed.**\n\n")
    # Per family and voxel size: cases, failures, steps over the expected count, level-set time.
    groups = {}
    for r in complete:
        groups.setdefault((r["family"], r["voxel_mm"]), []).append(r)
    md.write("| family | voxel mm | cases | failed | steps (median, max) | steps / expected (max) | level set s (median) |\n")
    md.write("|---|---|---|---|---|---|---|\n")
    for (fam, h), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], float(kv[0][1]))):
        steps = sorted(int(r["steps"]) for r in rs)
        exp = max(int(r["steps"]) / max(1, int(r["expected_steps"])) for r in rs)
        t = sorted(float(r["level_set_s"]) for r in rs)
        md.write(f"| {fam} | {h} | {len(rs)} | {sum(1 for r in rs if r['failures'])} | {steps[len(steps) // 2]}, "
                 f"{steps[-1]} | {exp:.2f} | {t[len(t) // 2]:.3f} |\n")
    md.write(f"\n![steps and level-set time against voxel size]({os.path.relpath(args.plot, os.path.dirname(args.markdown) or '.')})\n")
    if failed:
        md.write("\n## Failed cases\n\n")
        thin = [float(r["cortex_mm"]) / float(r["voxel_mm"]) for r in failed
                if r.get("cortex_mm", "-") not in ("-", "") and r.get("voxel_mm")]
        passed_thin = [float(r["cortex_mm"]) / float(r["voxel_mm"]) for r in complete
                       if not r.get("failures") and r.get("cortex_mm", "-") not in ("-", "")]
        if thin and len(thin) == len(failed):
            md.write(f"Every failed case has a cortex at most {max(thin):.2f} voxels thick (its thickness over the voxel "
                     f"size); every tube with a thicker cortex passed "
                     f"({sum(1 for t in passed_thin if t > max(thin))} cases).\n\n")
        md.write("What these cases are, and what the flush patches do on thin cortices: `docs/algorithm.md`, "
                 "\"Flush patches\".\n\n")
        def thin(r):
            return r.get("thin_wall", "") == "1"
        warned = [r for r in complete if thin(r)]
        unwarned = [r["case"] for r in failed if not thin(r)]
        md.write(f"`thin_wall` (the bone under R under 1.9 voxels, or a stretch of it under 1.7; columns "
                 f"`wall_under_r_vox`, `thinnest_stretch_vox`, `thin_wall`) is said of "
                 f"{len(warned)} cases, {sum(1 for r in warned if r.get('failures'))} of them failed; "
                 + ("every failed case is among them.\n\n" if not unwarned else
                    f"failed without it: {', '.join(unwarned)}.\n\n"))
        for r in failed:
            ratio = ""
            if r.get("cortex_mm", "-") not in ("-", "") and r.get("voxel_mm"):
                ratio = f" (cortex {float(r['cortex_mm']) / float(r['voxel_mm']):.2f} voxels)"
            md.write(f"- `{r['case']}`{ratio}: {r['failures']}\n")
    md.write(f"\nAll rows: `{args.tsv}`.\n")

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for fam, marker in (("tube", "o"), ("long-bone", "s")):
        rs = [r for r in complete if r["family"] == fam]
        if not rs:
            continue
        hs = [float(r["voxel_mm"]) for r in rs]
        ax[0].scatter(hs, [int(r["steps"]) / max(1, int(r["expected_steps"])) for r in rs], s=8, marker=marker,
                      label=fam, alpha=0.6)
        ax[1].scatter(hs, [float(r["level_set_s"]) for r in rs], s=8, marker=marker, label=fam, alpha=0.6)
    ax[0].axhline(1.5, color="r", lw=0.8)
    ax[0].set_xlabel("voxel size [mm]")
    ax[0].set_ylabel("steps / (landing/γ + τ_max + 1)")
    ax[0].set_title("level-set steps")
    ax[1].set_xlabel("voxel size [mm]")
    ax[1].set_ylabel("level set [s], 1 thread")
    ax[1].set_yscale("log")
    ax[1].set_title("level-set time")
    for a in ax:
        a.legend()
        a.grid(alpha=0.3)
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.plot) or ".", exist_ok=True)
    fig.savefig(args.plot, dpi=110)
except ImportError:
    print("matplotlib missing (python3-matplotlib): no plot", file=sys.stderr)

print(f"{len(rows)} cases, {len(failed)} failed, {minutes:.1f} min; {args.markdown}, {args.tsv}")
sys.exit(1 if failed or timed_out else 0)
