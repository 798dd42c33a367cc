#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Check a ctfix ``report.html`` in headless Chromium.

The script opens the report in a headless Chromium (driven over the Chrome
DevTools Protocol, no third-party packages beyond Debian's python3-websocket,
python3-pil and python3-numpy) and checks that

* the page renders its WebGL viewer and reports itself ready,
* nothing goes wrong while it does: no uncaught exception, no
  ``console.error`` / ``console.assert`` failure, no ``error`` log entry, and
  no network request other than the page itself and ``data:`` / ``blob:``
  URLs (the report must be self-contained),
* the expected 3D objects are present and each has a visibility checkbox,
* the canvas actually shows something (enough non-background pixels) and the
  expected object colours are visible,
* toggling an object's checkbox hides it and toggling again brings it back.

Page contract (the C++ report writer follows it):

* The WebGL canvas has id ``ctfix-viewer``.
* After at least one frame has been rendered the page sets::

      window.ctfixViewer = {
          ready: true,
          frames: <int, incremented on every render>,
          objects: ["R", "bone", "planes", "picks", "plate", "fixture", ...]
      }

* One checkbox per object: ``<input type="checkbox" data-object="NAME">``.
  Clicking it toggles the object's visibility and the page re-renders
  (``frames`` increases).
* Object base colours (RGB 0-255; the viewer shades them, so only hue and
  saturation are compared): R orange (240,140,20); fixture / plate blue
  (60,110,230); bone light grey (200,200,195, translucent); planes
  translucent green; picks red.  The background is white or very light grey
  (>= 235 in every channel).

Exit status: 0 when every check passed, 1 when a check failed (each failure
printed on its own line prefixed ``FAIL:``), 2 when Chromium is missing or
cannot be started, or the command line is wrong.
"""

import argparse
import base64
import colorsys
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
import pathlib

import numpy as np
import websocket
from PIL import Image

# Colours used when the command line does not name one.  Only R is checked
# by default (see --colour-of); the others are used to decide whether a
# toggled object disappeared.
DEFAULT_COLOURS = {
    "R": (240, 140, 20),
    "fixture": (60, 110, 230),
    "plate": (60, 110, 230),
    "picks": (220, 30, 30),
}

HUE_TOLERANCE_DEG = 12.0
MIN_SATURATION = 0.45
MIN_VALUE = 0.2
MIN_COLOUR_FRACTION = 0.005     # 0.5 % of the canvas pixels
GONE_COLOUR_FRACTION = 0.0005   # 0.05 %
BACKGROUND_MIN = 235
BACKGROUND_CORNER_TOLERANCE = 6
# Toggling an object whose colour is not hue-detectable (e.g. grey bone):
# at least this fraction of the canvas must change, and toggling back must
# restore the image to within RESTORE_DIFF_FRACTION.
MIN_CHANGED_FRACTION = 0.002
RESTORE_DIFF_FRACTION = 0.002
PIXEL_DIFF_THRESHOLD = 24

SWIFTSHADER_FLAGS = [
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


class StartupError(Exception):
    """Chromium is missing or could not be started / connected to."""


class CdpError(Exception):
    """A DevTools command failed or timed out."""


class CdpCommandError(CdpError):
    """Chromium answered a DevTools command with an error."""


class JsError(Exception):
    """A Runtime.evaluate expression threw."""


class Fatal(Exception):
    """A check failed in a way that makes the remaining checks pointless."""


# --------------------------------------------------------------------------
# Chromium process


def _set_parent_death_signal():
    """Runs in the child before exec: die with SIGKILL if we die."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except Exception:  # pragma: no cover - best effort only
        pass


class Browser:
    def __init__(self, executable, width, height, timeout):
        self.executable = executable
        self.width = width
        self.height = height
        self.timeout = timeout
        self.tmpdir = None
        self.proc = None
        self.stderr_file = None
        self.stderr_path = None
        self.port = None

    def start(self):
        self.tmpdir = tempfile.mkdtemp(prefix="ctfix-report-check-")
        profile = os.path.join(self.tmpdir, "profile")
        os.mkdir(profile)
        self.stderr_path = os.path.join(self.tmpdir, "chromium-stderr.log")
        self.stderr_file = open(self.stderr_path, "wb")
        cmd = [
            self.executable,
            "--headless",
            "--no-sandbox",
            *SWIFTSHADER_FLAGS,
            "--user-data-dir=" + profile,
            "--remote-debugging-port=0",
            "--window-size=%d,%d" % (self.width, self.height),
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--disable-background-networking",
            "--disable-sync",
            "--disable-component-update",
            "--hide-scrollbars",
            "--mute-audio",
            "about:blank",
        ]
        try:
            self.proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=self.stderr_file,
                stderr=self.stderr_file,
                start_new_session=True,
                preexec_fn=_set_parent_death_signal,
            )
        except OSError as exc:
            raise StartupError("cannot run %s: %s" % (self.executable, exc))

        port_file = os.path.join(profile, "DevToolsActivePort")
        deadline = time.monotonic() + min(self.timeout, 30.0) + 5.0
        while True:
            if self.proc.poll() is not None:
                raise StartupError(
                    "chromium exited with status %d during start-up"
                    % self.proc.returncode)
            try:
                with open(port_file) as fh:
                    first = fh.readline().strip()
                if first:
                    self.port = int(first)
                    break
            except (OSError, ValueError):
                pass
            if time.monotonic() > deadline:
                raise StartupError(
                    "chromium did not write DevToolsActivePort in time")
            time.sleep(0.05)

    def page_websocket_url(self):
        url = "http://127.0.0.1:%d/json/list" % self.port
        deadline = time.monotonic() + 10.0
        last_error = None
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(url, timeout=5) as resp:
                    targets = json.loads(resp.read().decode("utf-8"))
                for target in targets:
                    if (target.get("type") == "page"
                            and target.get("webSocketDebuggerUrl")):
                        return target["webSocketDebuggerUrl"]
                last_error = "no page target yet"
            except (OSError, ValueError) as exc:
                last_error = str(exc)
            time.sleep(0.1)
        raise StartupError("cannot find chromium's page target: %s"
                           % last_error)

    def stderr_tail(self, lines=40):
        if not self.stderr_path or not os.path.exists(self.stderr_path):
            return ""
        try:
            if self.stderr_file:
                self.stderr_file.flush()
            with open(self.stderr_path, "rb") as fh:
                data = fh.read()
        except OSError:
            return ""
        text = data.decode("utf-8", "replace").splitlines()
        return "\n".join(text[-lines:])

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            # The launcher execs the real binary, which leads a fresh
            # session (start_new_session); signal that process group only.
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.killpg(self.proc.pid, sig)
                except (ProcessLookupError, PermissionError):
                    break
                try:
                    self.proc.wait(timeout=5)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if self.proc is not None:
            # Reap any helper processes left in the group.
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        if self.stderr_file is not None:
            self.stderr_file.close()
            self.stderr_file = None

    def cleanup(self):
        if self.tmpdir:
            shutil.rmtree(self.tmpdir, ignore_errors=True)
            self.tmpdir = None
            self.stderr_path = None


# --------------------------------------------------------------------------
# Minimal DevTools protocol client


class Cdp:
    def __init__(self, ws_url, timeout):
        self.timeout = timeout
        self.next_id = 0
        self.events = []
        # Chromium refuses websocket clients that send an Origin header
        # unless --remote-allow-origins is given; just send none.
        self.ws = websocket.create_connection(
            ws_url, timeout=timeout, suppress_origin=True)

    def close(self):
        try:
            self.ws.close()
        except Exception:
            pass

    def _recv(self, deadline):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise CdpError("timed out waiting for chromium")
        self.ws.settimeout(remaining)
        try:
            raw = self.ws.recv()
        except websocket.WebSocketTimeoutException:
            raise CdpError("timed out waiting for chromium")
        except (websocket.WebSocketException, OSError) as exc:
            raise CdpError("lost connection to chromium: %s" % exc)
        return json.loads(raw)

    def send(self, method, params=None, timeout=None):
        self.next_id += 1
        msg_id = self.next_id
        payload = {"id": msg_id, "method": method, "params": params or {}}
        try:
            self.ws.send(json.dumps(payload))
        except (websocket.WebSocketException, OSError) as exc:
            raise CdpError("lost connection to chromium: %s" % exc)
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            msg = self._recv(deadline)
            if msg.get("id") == msg_id:
                if "error" in msg:
                    raise CdpCommandError("%s failed: %s" % (
                        method, msg["error"].get("message", msg["error"])))
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def pump(self, seconds):
        """Collect events for a while."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                msg = self._recv(deadline)
            except CdpError:
                break
            if "method" in msg:
                self.events.append(msg)

    def evaluate(self, expression, await_promise=False, timeout=None):
        result = self.send("Runtime.evaluate", {
            "expression": expression,
            "returnByValue": True,
            "awaitPromise": await_promise,
        }, timeout=timeout)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            exc = details.get("exception", {})
            raise JsError(exc.get("description") or details.get("text")
                          or "exception")
        return result.get("result", {}).get("value")


# --------------------------------------------------------------------------
# Image analysis


def decode_png(data_b64):
    img = Image.open(io.BytesIO(base64.b64decode(data_b64)))
    img.load()
    return img


def to_rgb_array(img):
    return np.asarray(img.convert("RGB"), dtype=np.int16)


def background_mask(rgb):
    light = np.all(rgb >= BACKGROUND_MIN, axis=2)
    corner = rgb[0, 0]
    like_corner = np.all(np.abs(rgb - corner) <= BACKGROUND_CORNER_TOLERANCE,
                         axis=2)
    return light | like_corner


def coverage(rgb):
    if rgb.size == 0:
        return 0.0
    return float(1.0 - background_mask(rgb).mean())


def hsv_arrays(rgb):
    """Hue in degrees [0, 360), saturation and value in [0, 1]."""
    f = rgb.astype(np.float64) / 255.0
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    maxc = f.max(axis=2)
    minc = f.min(axis=2)
    delta = maxc - minc
    value = maxc
    with np.errstate(divide="ignore", invalid="ignore"):
        sat = np.where(maxc > 0, delta / maxc, 0.0)
        safe = np.where(delta > 0, delta, 1.0)
        rc = (maxc - r) / safe
        gc = (maxc - g) / safe
        bc = (maxc - b) / safe
    hue = np.where(r == maxc, bc - gc,
                   np.where(g == maxc, 2.0 + rc - bc, 4.0 + gc - rc))
    hue = (hue / 6.0) % 1.0
    hue = np.where(delta > 0, hue, 0.0)
    return hue * 360.0, sat, value


def colour_fraction(rgb, colour):
    if rgb.size == 0:
        return 0.0
    target_h, _, _ = colorsys.rgb_to_hsv(*(c / 255.0 for c in colour))
    target_h *= 360.0
    hue, sat, val = hsv_arrays(rgb)
    diff = np.abs(hue - target_h)
    diff = np.minimum(diff, 360.0 - diff)
    mask = (diff <= HUE_TOLERANCE_DEG) & (sat >= MIN_SATURATION) & \
        (val >= MIN_VALUE)
    return float(mask.mean())


def colour_is_detectable(colour):
    _, s, v = colorsys.rgb_to_hsv(*(c / 255.0 for c in colour))
    return s >= MIN_SATURATION and v >= MIN_VALUE


def changed_fraction(a, b):
    if a.shape != b.shape:
        return 1.0
    return float((np.abs(a - b).max(axis=2) > PIXEL_DIFF_THRESHOLD).mean())


def pct(x):
    return "%.2f%%" % (100.0 * x)


# --------------------------------------------------------------------------
# The checks


def js_string(s):
    return json.dumps(s)


RAF2 = ("new Promise(function (resolve) {"
        " requestAnimationFrame(function () {"
        "  requestAnimationFrame(function () { resolve(true); }); }); })")


class Checker:
    def __init__(self, args, cdp, page_url):
        self.args = args
        self.cdp = cdp
        self.page_url = page_url
        self.failures = []
        self.summary = []

    def fail(self, message):
        self.failures.append(message)

    # -- helpers -----------------------------------------------------------

    def wait_frames(self):
        self.cdp.evaluate(RAF2, await_promise=True)

    def canvas_screenshot(self):
        rect = self.cdp.evaluate(
            "(function () {"
            " var c = document.getElementById('ctfix-viewer');"
            " if (!c) return null;"
            " c.scrollIntoView({block: 'nearest', inline: 'nearest'});"
            " var r = c.getBoundingClientRect();"
            " return {x: r.left + window.scrollX, y: r.top + window.scrollY,"
            "         width: r.width, height: r.height,"
            "         tag: c.tagName}; })()")
        if rect is None:
            raise Fatal("no element with id 'ctfix-viewer'")
        if rect.get("tag", "").upper() != "CANVAS":
            self.fail("#ctfix-viewer is a <%s>, not a <canvas>"
                      % rect.get("tag", "?").lower())
        if rect["width"] < 1 or rect["height"] < 1:
            raise Fatal("canvas #ctfix-viewer has zero size (%gx%g)"
                        % (rect["width"], rect["height"]))
        result = self.cdp.send("Page.captureScreenshot", {
            "format": "png",
            "clip": {"x": rect["x"], "y": rect["y"],
                     "width": rect["width"], "height": rect["height"],
                     "scale": 1},
        })
        img = decode_png(result["data"])
        return img, rect

    def viewer_state(self):
        return self.cdp.evaluate(
            "(function () { var v = window.ctfixViewer;"
            " if (!v) return null;"
            " return {ready: !!v.ready, frames: v.frames,"
            "         objects: Array.isArray(v.objects) ?"
            "             v.objects.map(String) : null}; })()")

    def checkbox_state(self, name):
        return self.cdp.evaluate(
            "(function () { var el = document.querySelector("
            "'input[data-object=' + JSON.stringify(%s) + ']');"
            " if (!el) return null;"
            " return {checked: el.checked, type: el.type}; })()"
            % js_string(name))

    # -- steps ---------------------------------------------------------------

    def navigate(self):
        for domain in ("Network", "Runtime", "Log", "Page"):
            self.cdp.send(domain + ".enable")
        result = self.cdp.send("Page.navigate", {"url": self.page_url})
        if result.get("errorText"):
            raise Fatal("cannot load %s: %s"
                        % (self.page_url, result["errorText"]))

    def wait_ready(self):
        deadline = time.monotonic() + self.args.timeout
        while True:
            try:
                ready = self.cdp.evaluate(
                    "!!(window.ctfixViewer && window.ctfixViewer.ready)",
                    timeout=max(1.0, deadline - time.monotonic()))
            except (JsError, CdpCommandError):
                # Not defined yet, or the execution context went away while
                # the navigation replaced about:blank: try again.
                ready = False
            except CdpError as exc:
                raise Fatal("viewer never became ready (the page did not "
                            "respond within %gs: %s)" % (self.args.timeout,
                                                         exc))
            if ready:
                return
            if time.monotonic() >= deadline:
                raise Fatal("viewer never became ready (window.ctfixViewer."
                            "ready not true after %gs)" % self.args.timeout)
            self.cdp.pump(0.1)

    def check_objects(self, state):
        objects = state.get("objects")
        if objects is None:
            self.fail("window.ctfixViewer.objects is not an array")
            objects = []
        frames = state.get("frames")
        if not isinstance(frames, int) or isinstance(frames, bool) or \
                frames < 1:
            self.fail("window.ctfixViewer.frames should be an int >= 1, "
                      "got %r" % (frames,))
        for name in self.expected:
            if name not in objects:
                self.fail("object %r missing from ctfixViewer.objects %r"
                          % (name, objects))
            box = self.checkbox_state(name)
            if box is None:
                self.fail('no checkbox input[data-object="%s"]' % name)
            elif box.get("type") != "checkbox":
                self.fail('input[data-object="%s"] has type %r, not '
                          '"checkbox"' % (name, box.get("type")))
        self.objects = objects
        self.summary.append("objects=%s" % ",".join(objects))

    def colour_for(self, name):
        if name in self.colours:
            return self.colours[name]
        return DEFAULT_COLOURS.get(name)

    def check_picture(self):
        self.wait_frames()
        img, rect = self.canvas_screenshot()
        if self.args.screenshot:
            img.save(self.args.screenshot)
        rgb = to_rgb_array(img)
        cov = coverage(rgb)
        print("canvas %dx%d: coverage %s" % (rgb.shape[1], rgb.shape[0],
                                             pct(cov)))
        if cov < self.args.min_coverage:
            self.fail("canvas coverage %s is below --min-coverage %s"
                      % (pct(cov), pct(self.args.min_coverage)))
        self.summary.append("coverage=%s" % pct(cov))
        for name, colour in self.colours.items():
            if not colour_is_detectable(colour):
                self.fail("cannot look for %s's colour %r: too unsaturated "
                          "or dark to tell by hue" % (name, colour))
                continue
            frac = colour_fraction(rgb, colour)
            print("colour of %s %s: %s of canvas" % (
                name, ",".join(map(str, colour)), pct(frac)))
            if frac < MIN_COLOUR_FRACTION:
                self.fail("colour of %s (%s) covers only %s of the canvas "
                          "(need >= %s)" % (
                              name, ",".join(map(str, colour)), pct(frac),
                              pct(MIN_COLOUR_FRACTION)))
            self.summary.append("%s=%s" % (name, pct(frac)))
        return rgb

    def click_and_render(self, name):
        state = self.viewer_state() or {}
        before = state.get("frames")
        clicked = self.cdp.evaluate(
            "(function () { var el = document.querySelector("
            "'input[data-object=' + JSON.stringify(%s) + ']');"
            " if (!el) return null; el.click(); return el.checked; })()"
            % js_string(name))
        if clicked is None:
            raise Fatal('cannot toggle %s: no checkbox input[data-object="%s"]'
                        % (name, name))
        deadline = time.monotonic() + self.args.timeout
        while True:
            state = self.viewer_state() or {}
            now = state.get("frames")
            if isinstance(now, (int, float)) and isinstance(
                    before, (int, float)) and now > before:
                break
            if time.monotonic() >= deadline:
                raise Fatal("toggling %s did not re-render (ctfixViewer."
                            "frames stayed %r)" % (name, before))
            self.cdp.pump(0.05)
        self.wait_frames()
        img, _ = self.canvas_screenshot()
        return clicked, to_rgb_array(img)

    def others_visible(self, name):
        count = 0
        for other in self.objects:
            if other == name:
                continue
            box = self.checkbox_state(other)
            if box is None or box.get("checked"):
                count += 1
        return count

    def check_toggle(self, name, rgb_before):
        colour = self.colour_for(name)
        if colour is not None and not colour_is_detectable(colour):
            colour = None
        if self.objects and name not in self.objects:
            self.fail("--toggle %s: not in ctfixViewer.objects" % name)
        checked, rgb_off = self.click_and_render(name)
        cov_off = coverage(rgb_off)
        if colour is not None:
            frac_off = colour_fraction(rgb_off, colour)
            print("toggle %s, 1st click (checkbox now checked=%s): colour "
                  "%s, coverage %s" % (name, checked, pct(frac_off),
                                   pct(cov_off)))
            if frac_off >= GONE_COLOUR_FRACTION:
                self.fail("after toggling %s off its colour still covers %s "
                          "of the canvas (need < %s)" % (
                              name, pct(frac_off), pct(GONE_COLOUR_FRACTION)))
        else:
            diff = changed_fraction(rgb_before, rgb_off)
            print("toggle %s, 1st click (checkbox now checked=%s): %s of "
                  "pixels changed, coverage %s" % (name, checked, pct(diff),
                                            pct(cov_off)))
            if diff < MIN_CHANGED_FRACTION:
                self.fail("toggling %s off changed only %s of the canvas"
                          % (name, pct(diff)))
        if self.others_visible(name) > 0 and cov_off <= 0.0:
            self.fail("after toggling %s off the canvas is empty although "
                      "other objects are still shown" % name)

        checked, rgb_on = self.click_and_render(name)
        if colour is not None:
            frac_on = colour_fraction(rgb_on, colour)
            print("toggle %s, 2nd click (checkbox now checked=%s): colour %s"
                  % (name, checked, pct(frac_on)))
            if frac_on < MIN_COLOUR_FRACTION:
                self.fail("after toggling %s back on its colour covers only "
                          "%s of the canvas (need >= %s)" % (
                              name, pct(frac_on), pct(MIN_COLOUR_FRACTION)))
            self.summary.append("toggle %s: %s -> %s -> %s" % (
                name, pct(colour_fraction(rgb_before, colour)),
                pct(frac_off), pct(frac_on)))
        else:
            diff = changed_fraction(rgb_before, rgb_on)
            print("toggle %s, 2nd click (checkbox now checked=%s): %s of "
                  "pixels differ from the first picture"
                  % (name, checked, pct(diff)))
            if diff > RESTORE_DIFF_FRACTION:
                self.fail("toggling %s back on did not restore the picture "
                          "(%s of pixels differ)" % (name, pct(diff)))
            self.summary.append("toggle %s ok" % name)

    def page_screenshot(self):
        metrics = self.cdp.send("Page.getLayoutMetrics")
        size = metrics.get("cssContentSize") or metrics.get("contentSize")
        result = self.cdp.send("Page.captureScreenshot", {
            "format": "png",
            "captureBeyondViewport": True,
            "clip": {"x": 0, "y": 0,
                     "width": max(1, size["width"]),
                     "height": max(1, size["height"]),
                     "scale": 1},
        })
        with open(self.args.page_screenshot, "wb") as fh:
            fh.write(base64.b64decode(result["data"]))

    def check_events(self):
        own = urllib.parse.unquote(self.page_url.split("#", 1)[0])
        bad_urls = []
        for ev in self.cdp.events:
            method = ev.get("method")
            params = ev.get("params", {})
            if method == "Runtime.exceptionThrown":
                d = params.get("exceptionDetails", {})
                exc = d.get("exception", {})
                where = ""
                if d.get("url"):
                    line = d.get("lineNumber")
                    # CDP line numbers are 0-based.
                    where = " at %s:%s" % (d.get("url"), "?" if line is None
                                           else line + 1)
                self.fail("uncaught exception%s: %s" % (
                    where, exc.get("description") or d.get("text")))
            elif method == "Runtime.consoleAPICalled":
                if params.get("type") in ("error", "assert"):
                    texts = []
                    for arg in params.get("args", []):
                        if "value" in arg:
                            texts.append(str(arg["value"]))
                        else:
                            texts.append(arg.get("description")
                                         or arg.get("type", "?"))
                    self.fail("console.%s: %s" % (params["type"],
                                                  " ".join(texts)))
            elif method == "Log.entryAdded":
                entry = params.get("entry", {})
                if entry.get("level") == "error":
                    self.fail("log error (%s): %s%s" % (
                        entry.get("source", "?"), entry.get("text", ""),
                        (" [%s]" % entry["url"]) if entry.get("url") else ""))
            elif method == "Network.requestWillBeSent":
                url = params.get("request", {}).get("url", "")
                scheme = url.split(":", 1)[0].lower()
                if scheme in ("data", "blob"):
                    continue
                if urllib.parse.unquote(url.split("#", 1)[0]) == own:
                    continue
                if url not in bad_urls:
                    bad_urls.append(url)
        if bad_urls:
            self.fail("network requests outside the page (report must be "
                      "self-contained): %s" % ", ".join(bad_urls))

    def run(self):
        self.expected = [n for n in self.args.expect_objects if n]
        self.colours = dict(self.args.colour_of)
        if "R" in self.expected and "R" not in self.colours:
            self.colours["R"] = DEFAULT_COLOURS["R"]
        self.objects = []
        try:
            self.navigate()
            self.wait_ready()
            state = self.viewer_state() or {}
            self.check_objects(state)
            rgb = self.check_picture()
            for name in self.args.toggle:
                self.check_toggle(name, rgb)
            if self.args.page_screenshot:
                self.page_screenshot()
        except Fatal as exc:
            self.fail(str(exc))
        except JsError as exc:
            self.fail("evaluating in the page failed: %s" % exc)
        # Let late events (errors thrown by a pending frame, requests) in.
        try:
            self.cdp.pump(0.3)
            self.cdp.evaluate("1", timeout=5)
        except (CdpError, JsError):
            pass
        self.check_events()


# --------------------------------------------------------------------------
# Command line


def parse_colour(text):
    try:
        name, rgb = text.split("=", 1)
        parts = [int(p) for p in rgb.split(",")]
        if not name or len(parts) != 3 or not all(0 <= p <= 255
                                                   for p in parts):
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(
            "expected NAME=R,G,B with 0..255 components, got %r" % text)
    return name, tuple(parts)


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="Check a ctfix report.html in headless Chromium.")
    p.add_argument("html", metavar="HTML", help="report.html to check")
    p.add_argument("--expect-objects", default="",
                   type=lambda s: [x.strip() for x in s.split(",")
                                   if x.strip()],
                   help="comma-separated object names that must exist "
                        "(with checkboxes)")
    p.add_argument("--colour-of", "--color-of", action="append", default=[],
                   type=parse_colour, metavar="NAME=R,G,B",
                   help="require this object's colour to be visible "
                        "(default: R=240,140,20 when R is expected)")
    p.add_argument("--toggle", action="append", default=[], metavar="NAME",
                   help="toggle this object off and on and check it "
                        "disappears and comes back")
    p.add_argument("--min-coverage", type=float, default=0.05,
                   help="minimum fraction of non-background canvas pixels")
    p.add_argument("--screenshot", metavar="PATH",
                   help="save the canvas screenshot (PNG)")
    p.add_argument("--page-screenshot", metavar="PATH",
                   help="save a full-page screenshot (PNG)")
    p.add_argument("--chromium", default=None,
                   help="chromium executable (default: /usr/bin/chromium, "
                        "then chromium / chromium-browser on PATH)")
    p.add_argument("--timeout", type=float, default=60.0,
                   help="seconds to wait for the viewer / each step")
    p.add_argument("--width", type=int, default=1200)
    p.add_argument("--height", type=int, default=900)
    return p.parse_args(argv)


def find_chromium(requested):
    if requested:
        path = shutil.which(requested)
        return path
    for candidate in ("/usr/bin/chromium", "chromium", "chromium-browser",
                      "google-chrome"):
        path = shutil.which(candidate)
        if path:
            return path
    return None


def _raise_on_signal(signum, frame):
    print("check_report_html.py: interrupted by signal %d, cleaning up"
          % signum, file=sys.stderr)
    raise SystemExit(128 + signum)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    started = time.monotonic()
    html = pathlib.Path(args.html)
    if not html.is_file():
        print("error: %s: no such file" % args.html, file=sys.stderr)
        return 2
    page_url = html.resolve().as_uri()

    exe = find_chromium(args.chromium)
    if not exe:
        print("error: chromium not found (%s); install chromium or pass "
              "--chromium PATH" % (args.chromium or "/usr/bin/chromium"),
              file=sys.stderr)
        return 2

    signal.signal(signal.SIGTERM, _raise_on_signal)
    signal.signal(signal.SIGHUP, _raise_on_signal)

    browser = Browser(exe, args.width, args.height, args.timeout)
    cdp = None
    try:
        try:
            browser.start()
            cdp = Cdp(browser.page_websocket_url(), args.timeout)
        except (StartupError, websocket.WebSocketException, OSError) as exc:
            print("error: chromium failed to start: %s" % exc,
                  file=sys.stderr)
            tail = browser.stderr_tail()
            if tail:
                print("--- chromium stderr (tail) ---\n%s" % tail,
                      file=sys.stderr)
            return 2

        checker = Checker(args, cdp, page_url)
        try:
            checker.run()
        except CdpError as exc:
            checker.fail("DevTools: %s" % exc)
            checker.check_events()

        elapsed = time.monotonic() - started
        if checker.failures:
            for msg in checker.failures:
                print("FAIL: %s" % msg)
            tail = browser.stderr_tail()
            if tail:
                print("--- chromium stderr (tail) ---\n%s" % tail)
            print("report.html check FAILED for %s (%d failure%s, %.1fs)" % (
                args.html, len(checker.failures),
                "" if len(checker.failures) == 1 else "s", elapsed))
            return 1
        print("report.html check passed: %s (%s; %.1fs)" % (
            args.html, "; ".join(checker.summary), elapsed))
        return 0
    finally:
        if cdp is not None:
            cdp.close()
        browser.stop()
        browser.cleanup()


if __name__ == "__main__":
    sys.exit(main())
