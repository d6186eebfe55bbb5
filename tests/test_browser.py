"""Browser smoke test of the playground in a real JupyterLab: open a notebook that shows the app,
run it, type an instruction into the app and see the relevancy image and the phrases change.

Runs only where Debian's ``chromium`` and ``chromedriver`` (package chromium-driver) are on PATH;
skipped with the reason otherwise. No browser is ever downloaded, and no Python browser package is
needed: the test speaks the W3C WebDriver protocol (plain HTTP + JSON) to chromedriver with
urllib. JupyterLab runs on 127.0.0.1 with a random token and throw-away config, data, runtime and
workspace folders (JupyterLab otherwise restores old tabs and writes into ~/.local).

The notebook is written to a temp folder: it builds the same ``PlaygroundApp`` as notebook 07, on
an *untrained* GEM (the relevancy maps, which this test watches, need no training; notebook 07's
training cell would add minutes). Timing: ~30 s on an idle 2-core machine.
"""
from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
ELEMENT = "element-6066-11e4-a52e-4f735466cecf"  # the W3C WebDriver element reference key
PLACEHOLDER = "put the red blocks in a blue bowl"  # of the app's instruction box

pytestmark = pytest.mark.skipif(
    not (CHROMIUM and CHROMEDRIVER),
    reason="browser smoke test needs Debian chromium + chromedriver on PATH "
           "(apt-get install chromium chromium-driver); not found: "
           + ", ".join(n for n, p in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if not p))

NOTEBOOK_CELLS = [
    "import torch\n"
    "from gem_lite.clip.backends import load_backend\n"
    "from gem_lite.relevancy.extractor import RelevancyExtractor\n"
    "from gem_lite.training.agent import Agent\n"
    "from gem_lite.training.policies import make_policy\n"
    "from gem_lite.viz.playground import Playground, PlaygroundApp\n"
    "TASK = 'put-block-in-bowl-seen-colors'\n"
    "backend = load_backend('tiny-sim')\n"
    "torch.manual_seed(0)\n"
    "agent = Agent(make_policy('gem', backend.embed_dim, backend.name), RelevancyExtractor(backend), (TASK,))\n"
    "pg = Playground(agent, TASK, 10001, 'test')",
    "app = PlaygroundApp(pg, tasks=[TASK])\napp.widget",
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def http(method: str, url: str, body: dict | None = None, timeout: float = 60) -> dict:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            return json.loads(resp.read() or b"{}")
    except urllib.error.HTTPError as err:
        raise RuntimeError(f"{method} {url} -> {err.code}: {err.read()[:500]!r}") from err


def wait_for(what: str, fn, timeout: float, every: float = 0.5):
    """Poll ``fn`` until it returns something truthy; fail with ``what`` after ``timeout`` s."""
    end, last = time.monotonic() + timeout, None
    while time.monotonic() < end:
        try:
            value = fn()
            if value:
                return value
        except (OSError, RuntimeError) as err:  # server not up yet, element gone stale
            last = err
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what} (last error: {last})")


class WebDriver:
    """The few W3C WebDriver commands this test needs, against a local chromedriver."""

    def __init__(self, port: int):
        self.base = f"http://127.0.0.1:{port}"
        args = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1600,1200",
                "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
        caps = {"capabilities": {"alwaysMatch": {"browserName": "chrome",
                                                 "goog:chromeOptions": {"binary": CHROMIUM, "args": args}}}}
        self.session = http("POST", f"{self.base}/session", caps)["value"]["sessionId"]

    def cmd(self, method: str, path: str, body: dict | None = None):
        return http(method, f"{self.base}/session/{self.session}{path}", body)["value"]

    def get(self, url: str) -> None:
        self.cmd("POST", "/url", {"url": url})

    def js(self, script: str, *args):
        return self.cmd("POST", "/execute/sync", {"script": script, "args": list(args)})

    def find(self, css: str) -> list[str]:
        return [e[ELEMENT] for e in self.cmd("POST", "/elements", {"using": "css selector", "value": css})]

    def type(self, element: str, text: str) -> None:
        self.cmd("POST", f"/element/{element}/value", {"text": text})

    def screenshot(self, path: Path) -> None:
        import base64

        path.write_bytes(base64.b64decode(self.cmd("GET", "/screenshot")))

    def quit(self) -> None:
        try:
            http("DELETE", f"{self.base}/session/{self.session}", timeout=10)
        except (OSError, RuntimeError):
            pass


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.fixture
def jupyterlab(tmp_path):
    """A JupyterLab server on a free loopback port with a smoke notebook; yields (base url, token)."""
    pytest.importorskip("jupyterlab")
    nbformat = pytest.importorskip("nbformat")
    root = tmp_path / "root"
    root.mkdir()
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(src) for src in NOTEBOOK_CELLS]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, root / "smoke.ipynb")
    port, token = free_port(), secrets.token_hex(16)
    env = {**os.environ, "GEM_LITE_FAST": "1", "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])),
           "JUPYTER_CONFIG_DIR": str(tmp_path / "config"), "JUPYTER_DATA_DIR": str(tmp_path / "data"),
           "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime"), "HF_HUB_OFFLINE": "1"}
    log = open(tmp_path / "jupyterlab.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "jupyterlab", "--no-browser", "--ip=127.0.0.1", f"--port={port}",
                             f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root}",
                             f"--LabApp.workspaces_dir={tmp_path / 'workspaces'}", "--LabApp.expose_app_in_browser=True",
                             "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
                            + (["--allow-root"] if os.geteuid() == 0 else []),  # CI containers run as root
                            env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for("JupyterLab to start", lambda: http("GET", f"{base}/api/status?token={token}", timeout=5), 90)
        yield base, token, tmp_path
    finally:
        stop(proc)
        log.close()


@pytest.fixture
def browser(tmp_path):
    port = free_port()
    proc = subprocess.Popen([CHROMEDRIVER, f"--port={port}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for("chromedriver", lambda: http("GET", f"http://127.0.0.1:{port}/status", timeout=5)["value"]["ready"], 30)
        driver = WebDriver(port)
        try:
            yield driver
        finally:
            driver.quit()
    finally:
        stop(proc)


def image_sources(driver: WebDriver) -> list[str]:
    return driver.js("return Array.from(document.querySelectorAll('img.widget-image')).map(i => i.src);")


def input_values(driver: WebDriver) -> list[str]:
    return driver.js("return Array.from(document.querySelectorAll('.widget-text input')).map(i => i.value);")


def test_typing_an_instruction_in_jupyterlab_changes_the_maps(jupyterlab, browser):
    base, token, tmp = jupyterlab
    browser.get(f"{base}/lab/tree/smoke.ipynb?token={token}&reset")
    try:
        wait_for("the notebook and its kernel", lambda: browser.js(
            "const app = window.jupyterapp; const w = app && app.shell.currentWidget;"
            "return !!(w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel"
            " && w.sessionContext.session.kernel.status === 'idle');"), 120)
        browser.js("window.jupyterapp.commands.execute('notebook:run-all-cells');")
        # two images (relevancy, actions) with content, and the phrases of the scene's instruction
        wait_for("the playground's images", lambda: len([s for s in image_sources(browser) if s]) >= 2, 300)
        before = image_sources(browser)
        assert "blue block" in input_values(browser) and "brown bowl" in input_values(browser)

        box = wait_for("the instruction box", lambda: browser.find(f'input[placeholder="{PLACEHOLDER}"]'), 30)[0]
        browser.type(box, "put the red blocks in a purple bowl\ue007")  # \ue007: Enter submits the value
        wait_for("the phrases to follow the instruction",
                 lambda: {"red block", "purple bowl"} <= set(input_values(browser)), 180)
        wait_for("the relevancy image to change", lambda: image_sources(browser)[0] != before[0], 60)
        errors = browser.js("return Array.from(document.querySelectorAll('.widget-html b')).map(b => b.textContent);")
        assert not errors, f"the app reported an error: {errors}"
    except BaseException:
        shot = tmp / "failure.png"
        try:
            browser.screenshot(shot)
        except (OSError, RuntimeError):
            pass
        print(f"screenshot: {shot}; server log: {tmp / 'jupyterlab.log'}")
        raise
