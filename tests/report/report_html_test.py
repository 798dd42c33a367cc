#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""report.html in a real browser: the pages of `ctfix extract`, `ctfix run` and `ctfix fixture`
on the default phantom, opened in headless Chromium (software WebGL) by check_report_html.py.
Each page must render its 3D view (R's colour on the canvas, enough non-background pixels),
log no console error, fetch nothing, and hide/show an object when its checkbox is clicked.

    report_html_test.py CTFIX [--keep DIR]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
CHECK = os.path.join(HERE, "check_report_html.py")
FIXTURE_BLUE = "64,128,242"  # the fixture's colour in the page (0.25, 0.5, 0.95)


def run(cmd):
    print("+", " ".join(cmd), flush=True)
    done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if done.returncode != 0:
        print(done.stdout)
        sys.exit("command failed (exit %d): %s" % (done.returncode, " ".join(cmd)))
    return done.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ctfix")
    ap.add_argument("--keep", help="work in this folder and keep it")
    a = ap.parse_args()
    work = a.keep or tempfile.mkdtemp(prefix="ctfix-report-")
    os.makedirs(work, exist_ok=True)
    ct = os.path.join(work, "phantom.nii.gz")
    run([a.ctfix, "phantom", "--preset", "long-bone", "--out", ct, "--force", "-q"])
    s = json.load(open(ct + ".json"))["suggested"]
    xyz = lambda v: ",".join(repr(float(c)) for c in v)
    common = ["--ct", ct, "--threshold", str(s["threshold_hu"]), "--hole-diameter", str(s["hole_diameter_mm"]),
              "--start=" + xyz(s["start_lps_mm"]), "--end=" + xyz(s["end_lps_mm"]), "-q", "--force"]
    extract, runDir, fixture = (os.path.join(work, d) for d in ("extract", "run", "fixture"))
    run([a.ctfix, "extract"] + common + ["--out", extract])
    run([a.ctfix, "run"] + common + ["--out", runDir])
    run([a.ctfix, "fixture", "--surface-from", extract, "--out", fixture, "--force", "-q"])
    failures = 0
    for page, extra in (
            (extract, ["--expect-objects", "R,bone,planes,picks", "--toggle", "R"]),
            (runDir, ["--expect-objects", "R,bone,fixture,plate,planes,picks", "--colour-of", "fixture=" + FIXTURE_BLUE,
                      "--toggle", "fixture"]),
            (fixture, ["--expect-objects", "R,fixture,plate", "--colour-of", "fixture=" + FIXTURE_BLUE,
                       "--toggle", "R"])):
        html = os.path.join(page, "report.html")
        cmd = [sys.executable, CHECK, html, "--screenshot", os.path.join(page, "viewer.png")] + extra
        print("+", " ".join(cmd), flush=True)
        failures += subprocess.run(cmd).returncode != 0
    if not a.keep:
        subprocess.run(["rm", "-rf", work])
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
