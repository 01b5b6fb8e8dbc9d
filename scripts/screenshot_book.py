"""Screenshots of a built book with the network off, and a check of what they show.

    python scripts/screenshot_book.py [HTML_DIR] [OUT_DIR] [--browser PATH] [--only PAGE ...]
        [--first-screen PAGE ...] [--element PAGE#ID ...]

Defaults: _build/smoke/_build/html and _build/screenshots. One full-page PNG per chapter
(or per page named by --only); --first-screen adds PAGE-first.png, what a reader sees
before scrolling; --element adds PAGE-ID.png, one figure or table cut from its page.

The browser is any Chromium (Debian's `chromium`, Chrome, or a headless shell; also
$CHROMIUM). It is driven over the DevTools protocol, so a headless build without the
`--screenshot` switch works too. Its proxy is a closed local port and every request other
than file: and data: is recorded, so a page that tries to reach the network is named.
After each page settles the script asks it what it rendered: the number of typeset
formulas, any TeX left raw, and any import noise in its text. Exits 1 naming each problem.
"""
from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from websockets.sync.client import connect

from check_book import NOISE  # what no page may print, one list for both checks
OFFLINE_FLAGS = (
    "--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-quic", "--no-first-run", "--no-default-browser-check")
# What a page reports once it has settled: MathJax's output elements, TeX delimiters left
# in the text (a formula MathJax did not typeset), and the lines with import noise.
# The text is read node by node (innerText needs a layout a background page may lack),
# leaving out scripts, styles and MathJax's own output.
REPORT_JS = """(() => {
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT, {
    acceptNode: n => n.parentElement.closest('script, style, noscript, mjx-container')
      ? NodeFilter.FILTER_REJECT : NodeFilter.FILTER_ACCEPT});
  let text = '';
  while (walker.nextNode()) text += walker.currentNode.nodeValue + ' ';
  const raw = (text.match(/\\\\\\(|\\\\\\[|\\\\begin\\{/g) || []).length;
  const noise = %s.filter(n => text.includes(n));
  return JSON.stringify({formulas: document.querySelectorAll('mjx-container').length,
                         math_nodes: document.querySelectorAll('.math').length,
                         raw_tex: raw, noise: noise,
                         height: document.documentElement.scrollHeight});
})()""" % json.dumps(NOISE)


def find_browser(given: str | None) -> str:
    for candidate in (given, os.environ.get("CHROMIUM"), "chromium", "chromium-browser",
                      "google-chrome", "headless_shell"):
        if candidate and (shutil.which(candidate) or Path(candidate).is_file()):
            return shutil.which(candidate) or candidate
    sys.exit("no Chromium found: pass --browser PATH or set CHROMIUM "
             "(Debian: apt-get install chromium)")


class DevTools:
    """One browser, one page, commands over the DevTools protocol."""

    def __init__(self, browser: str, profile: Path, flags: tuple[str, ...] = OFFLINE_FLAGS):
        self.process = subprocess.Popen(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--remote-debugging-port=0", f"--user-data-dir={profile}", *flags,
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = profile / "DevToolsActivePort"
        for _ in range(300):
            if port_file.exists() and len(port_file.read_text().split()) >= 2:
                break
            if self.process.poll() is not None:
                sys.exit(f"{browser} exited with {self.process.returncode} before it listened")
            time.sleep(0.1)
        else:
            sys.exit(f"{browser} did not open its DevTools port in 30 s")
        port, path = port_file.read_text().split()[:2]
        self.stack = contextlib.ExitStack()
        self.socket = self.stack.enter_context(
            connect(f"ws://127.0.0.1:{port}{path}", max_size=2**30))
        self.next_id = 0
        self.events: list[dict] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target,
                                 flatten=True)["sessionId"]
        for domain in ("Page", "Network", "Runtime"):
            self.call(f"{domain}.enable", session=True)

    def call(self, method: str, session: bool = False, **params) -> dict:
        self.next_id += 1
        message = {"id": self.next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = self.session
        self.socket.send(json.dumps(message))
        while True:
            reply = json.loads(self.socket.recv(timeout=60))
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for(self, event: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(e.get("method") == event for e in self.events):
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no {event} in {timeout} s")
            self.events.append(json.loads(self.socket.recv(timeout=left)))

    def close(self) -> None:
        self.stack.close()
        self.process.terminate()
        self.process.wait(timeout=30)


def shoot(tools: DevTools, page: Path, png: Path, width: int) -> dict:
    tools.events.clear()
    tools.call("Emulation.setDeviceMetricsOverride", session=True, width=width, height=900,
               deviceScaleFactor=1, mobile=False)
    tools.call("Page.navigate", session=True, url=page.resolve().as_uri())
    tools.wait_for("Page.loadEventFired", timeout=60)
    # MathJax typesets after the load event: wait until the count of its output stops
    # growing (or the page has no formulas to typeset).
    report, last = {}, -1
    for _ in range(40):
        try:
            answer = tools.call("Runtime.evaluate", session=True, expression=REPORT_JS,
                                returnByValue=True)
        except RuntimeError as error:
            # A page that redirects (index.html to the first chapter) replaces its
            # context under the question: ask again once the new page stands.
            if "navigated or closed" not in str(error):
                raise
            time.sleep(0.5)
            continue
        if "value" not in answer["result"]:  # the page's script context is not ready yet
            time.sleep(0.5)
            continue
        report = json.loads(answer["result"]["value"])
        if report["formulas"] == last and (report["formulas"] or not report["math_nodes"]):
            break
        last = report["formulas"]
        time.sleep(0.5)
    if not report:
        raise RuntimeError(f"{page.name}: the page never answered")
    height = min(int(report["height"]), 16000)
    tools.call("Emulation.setDeviceMetricsOverride", session=True, width=width, height=height,
               deviceScaleFactor=1, mobile=False)
    shot = tools.call("Page.captureScreenshot", session=True, format="png",
                      captureBeyondViewport=True)
    png.write_bytes(base64.b64decode(shot["data"]))
    report["requests"] = sorted({
        e["params"]["request"]["url"] for e in tools.events
        if e.get("method") == "Network.requestWillBeSent"
        and not e["params"]["request"]["url"].startswith(("file:", "data:", "blob:"))})
    return report


ELEMENT_JS = """(() => {
  const e = document.getElementById(%s);
  if (!e) return null;
  const r = e.getBoundingClientRect();
  return JSON.stringify({x: r.left + window.scrollX, y: r.top + window.scrollY,
                         width: r.width, height: r.height});
})()"""


def shoot_element(tools: DevTools, element_id: str, png: Path) -> bool:
    """Cut the element with this id from the page shot last; False if the page has none."""
    answer = tools.call("Runtime.evaluate", session=True, returnByValue=True,
                        expression=ELEMENT_JS % json.dumps(element_id))
    value = answer["result"].get("value")
    if not value:
        return False
    box = json.loads(value)
    pad = 8  # the caption's first line and the figure's edge, not cut flush
    clip = {"x": max(box["x"] - pad, 0), "y": max(box["y"] - pad, 0),
            "width": box["width"] + 2 * pad, "height": box["height"] + 2 * pad, "scale": 1}
    # The viewport already spans the whole page (`shoot`), so page and viewport agree.
    shot = tools.call("Page.captureScreenshot", session=True, format="png", clip=clip)
    png.write_bytes(base64.b64decode(shot["data"]))
    return True


def first_screen(tools: DevTools, png: Path, width: int, height: int = 900) -> None:
    """What a reader sees of the page shot last before scrolling."""
    clip = {"x": 0, "y": 0, "width": width, "height": height, "scale": 1}
    shot = tools.call("Page.captureScreenshot", session=True, format="png", clip=clip)
    png.write_bytes(base64.b64decode(shot["data"]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("html_dir", nargs="?", default="_build/smoke/_build/html", type=Path)
    parser.add_argument("out_dir", nargs="?", default="_build/screenshots", type=Path)
    parser.add_argument("--browser", help="a Chromium executable (default: $CHROMIUM, then PATH)")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--only", nargs="+", metavar="PAGE", help="shoot only these pages")
    parser.add_argument("--first-screen", nargs="+", default=[], metavar="PAGE")
    parser.add_argument("--element", nargs="+", default=[], metavar="PAGE#ID")
    args = parser.parse_args()
    pages = [p for p in sorted(args.html_dir.glob("*.html"))
             if p.stem not in ("genindex", "search") and (not args.only or p.stem in args.only)]
    elements: dict[str, list[str]] = {}
    for spec in args.element:
        page_name, _, element_id = spec.partition("#")
        if not element_id:
            sys.exit(f"--element: expected PAGE#ID, got {spec!r}")
        elements.setdefault(page_name, []).append(element_id)
    if not pages:
        sys.exit(f"{args.html_dir}: no pages (build the book first: make book-smoke)")
    args.out_dir.mkdir(parents=True, exist_ok=True)
    problems = []
    with tempfile.TemporaryDirectory() as profile:
        tools = DevTools(find_browser(args.browser), Path(profile))
        try:
            for page in pages:
                png = args.out_dir / f"{page.stem}.png"
                report = shoot(tools, page, png, args.width)
                print(f"{png}: {report['formulas']} formulas typeset, "
                      f"{report['raw_tex']} raw TeX, {len(report['requests'])} network requests")
                if report["math_nodes"] and not report["formulas"]:
                    problems.append(f"{page.name}: formulas left untypeset")
                if report["raw_tex"]:
                    problems.append(f"{page.name}: {report['raw_tex']} TeX delimiters shown raw")
                problems += [f"{page.name}: shows {n!r}" for n in report["noise"]]
                problems += [f"{page.name}: tried the network: {u}" for u in report["requests"]]
                if page.stem in args.first_screen:
                    first_screen(tools, args.out_dir / f"{page.stem}-first.png", args.width)
                for element_id in elements.get(page.stem, []):
                    cut = args.out_dir / f"{page.stem}-{element_id}.png"
                    if shoot_element(tools, element_id, cut):
                        print(f"{cut}: cut from its page")
                    else:
                        problems.append(f"{page.name}: no element with id {element_id!r}")
        finally:
            tools.close()
    for problem in problems:
        print(problem, file=sys.stderr)
    print(f"{len(pages)} pages, {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
