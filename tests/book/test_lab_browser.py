"""The playground in a real browser: JupyterLab on 127.0.0.1, the chapter opened as a
notebook by jupytext, every cell run from the keyboard in headless Chromium over the
DevTools protocol; then its plot must show and no cell an error. The server is stopped at
the end, and a screenshot of the lab after the run is saved to docs/screenshots/.

Opt-in with --run-notebooks (after make book-smoke, whose smoke results the playground
loads); skipped, with the reason, where no Chromium or no JupyterLab is installed
(`make .venv/bin/.installed-lab`)."""
import base64
import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
SCREENSHOT = ROOT / "docs" / "screenshots" / "jupyterlab_playground.png"
# The network stays off, as for the book's screenshots, except the lab on the loopback.
LAB_FLAGS = ("--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=127.0.0.1",
             "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--no-first-run", "--no-default-browser-check")

# What the notebook shows: its cells, how many code cells have run (a number in their
# prompt) or are running ([*]), the images in outputs, and the error outputs' text.
STATE_JS = """(() => {
  const nb = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook');
  if (!nb) return JSON.stringify({ready: false});
  // Shift+Enter on the last cell adds an empty one: only cells with code count.
  const prompts = [...nb.querySelectorAll('.jp-CodeCell')]
    .filter(c => (c.querySelector('.jp-InputArea-editor') || {}).textContent.trim())
    .map(c => c.querySelector('.jp-InputArea-prompt').textContent.trim());
  const errors = [...nb.querySelectorAll(
      '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]')]
    .map(e => e.textContent).filter(t => /Traceback|Error/.test(t));
  const status = document.querySelector('.jp-Notebook-ExecutionIndicator');
  return JSON.stringify({ready: true, cells: nb.querySelectorAll('.jp-Cell').length,
    prompts: prompts, images: nb.querySelectorAll('.jp-RenderedImage img').length,
    errors: errors, idle: !!document.querySelector('.jp-NotebookPanel-toolbar') &&
      !prompts.some(p => p.includes('*')),
    kernel: (document.querySelector('.jp-KernelName') || {}).textContent || ''});
})()"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _devtools():
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import screenshot_book
    finally:
        sys.path.pop(0)
    return screenshot_book


def _state(tools) -> dict:
    answer = tools.call("Runtime.evaluate", session=True, expression=STATE_JS,
                        returnByValue=True)
    return json.loads(answer["result"].get("value") or '{"ready": false}')


def _wait(tools, done, timeout: float, what: str) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = _state(tools)
        if done(state):
            return state
        time.sleep(1.0)
    raise TimeoutError(f"{what} in {timeout:.0f} s; last seen: {state}")


def _key(tools, key: str, code: str, modifiers: int = 0, text: str = "") -> None:
    for kind in ("keyDown", "keyUp"):
        tools.call("Input.dispatchKeyEvent", session=True, type=kind, key=key, code=code,
                   windowsVirtualKeyCode={"Enter": 13, "Escape": 27}.get(key, 0),
                   modifiers=modifiers, text=text if kind == "keyDown" else "")


@pytest.mark.notebooks
def test_the_playground_runs_in_jupyterlab_in_a_real_browser(tmp_path):
    screenshot_book = _devtools()
    try:  # the screenshot script's own search: $CHROMIUM, then the usual names on PATH
        browser = screenshot_book.find_browser(None)
    except SystemExit as missing:
        pytest.skip(str(missing))
    jupyter = Path(sys.executable).parent / "jupyter"
    if subprocess.run([str(jupyter), "lab", "--version"], capture_output=True).returncode:
        pytest.skip("no JupyterLab in this environment: make .venv/bin/.installed-lab")

    # The lab serves a copy of the chapters: its autosave and checkpoints (and the empty
    # cell Shift+Enter adds at the end) must never write into the repository's book/.
    served = tmp_path / "book"
    shutil.copytree(ROOT / "book", served, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    port, token = _free_port(), secrets.token_hex(16)
    env = {**os.environ, "DDPG_BOOK_PROFILE": "smoke"}
    log = open(tmp_path / "lab.log", "w")
    server = subprocess.Popen(
        [str(jupyter), "lab", "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}",
         f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={served}",
         "--no-browser", "--allow-root", "--ServerApp.port_retries=0"],
        env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(120):
            try:
                urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2)
                break
            except OSError:
                if server.poll() is not None:
                    pytest.fail(f"JupyterLab exited: {(tmp_path / 'lab.log').read_text()[-2000:]}")
                time.sleep(0.5)
        profile = Path(tempfile.mkdtemp(dir=tmp_path))
        tools = screenshot_book.DevTools(browser, profile, flags=LAB_FLAGS)
        try:
            tools.call("Emulation.setDeviceMetricsOverride", session=True, width=1400,
                       height=1000, deviceScaleFactor=1, mobile=False)
            tools.call("Page.navigate", session=True,
                       url=f"{base}/lab/tree/playground.md?token={token}")
            state = _wait(tools, lambda s: s.get("ready") and s.get("cells", 0) > 5
                          and s.get("kernel") and "No Kernel" not in s["kernel"],
                          180, "the playground did not open as a notebook with a kernel")
            # Command mode on the first cell, then Shift+Enter through every cell.
            tools.call("Runtime.evaluate", session=True, expression=(
                "document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden) "
                ".jp-Cell .jp-InputPrompt').click()"))
            _key(tools, "Escape", "Escape")
            for _ in range(state["cells"]):
                _key(tools, "Enter", "Enter", modifiers=8)  # 8: Shift
                time.sleep(0.3)

            def all_ran(s):
                # A key pressed while the page was busy may be lost: press again whenever
                # nothing runs and a cell has not run yet (the active cell is the next one).
                if s.get("prompts") and not any("*" in p for p in s["prompts"]) and any(
                        not p.strip("[]: ").isdigit() for p in s["prompts"]):
                    _key(tools, "Enter", "Enter", modifiers=8)
                return s.get("prompts") and all(p.strip("[]: ").isdigit() for p in s["prompts"])

            state = _wait(tools, all_ran, 900, "not every code cell ran")
            state = _wait(tools, lambda s: s.get("images", 0) >= 2, 60,
                          "the plot and the animation did not show")
            assert not state["errors"], state["errors"]
            # The plot's cell comes before the animation's: scroll to it for the screenshot.
            tools.call("Runtime.evaluate", session=True, expression=(
                "document.querySelectorAll('.jp-NotebookPanel:not(.lm-mod-hidden) "
                ".jp-RenderedImage img')[0].scrollIntoView()"))
            time.sleep(1.0)
            shot = tools.call("Page.captureScreenshot", session=True, format="png")
            SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            SCREENSHOT.write_bytes(base64.b64decode(shot["data"]))
        finally:
            tools.close()
    finally:
        server.terminate()
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()
    assert server.returncode is not None
