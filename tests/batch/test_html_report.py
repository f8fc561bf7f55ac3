"""The HTML report of ``batch run``: built from a real run, loaded in headless Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from batch.cli import main
from batch.html_report import render_html, write_html_report
from batch.sinks import REPORT_SCHEMA, write_table
from data.board import load_board
from data.synth import render_scene

BOARD = load_board("nist-atb3")
GOAL_PATH = [[-30, 200], [100, 200], [200, 180], [300, 220], [410, 200]]
CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                        if Path("/usr/bin/chromium").exists() else None)


# --- a small Chrome DevTools protocol client -------------------------------------------------


class Browser:
    """Headless Chromium driven over the DevTools protocol (one page, flat sessions)."""

    def __init__(self, ws_url: str) -> None:
        import websocket  # websocket-client

        self.ws = websocket.create_connection(ws_url, timeout=30, suppress_origin=True)
        self._id = 0
        self.events: list[dict[str, Any]] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target,
                                 flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable", session=True)

    def call(self, method: str, session: bool = False, **params: Any) -> dict[str, Any]:
        """Send a command and return its result; events that arrive meanwhile are kept."""
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                result: dict[str, Any] = reply.get("result", {})
                return result
            self.events.append(reply)

    def wait_event(self, method: str, timeout_s: float = 20.0) -> dict[str, Any]:
        """Return the first event ``method`` (already received or next to come)."""
        deadline = time.monotonic() + timeout_s
        for ev in self.events:
            if ev.get("method") == method:
                return ev
        while time.monotonic() < deadline:
            ev = json.loads(self.ws.recv())
            self.events.append(ev)
            if ev.get("method") == method:
                return ev
        raise TimeoutError(method)

    def evaluate(self, expression: str) -> Any:
        """Evaluate JavaScript in the page; return its value."""
        res = self.call("Runtime.evaluate", session=True, expression=expression,
                        returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def console_errors(self) -> list[str]:
        """Return the console errors, uncaught exceptions and error log entries so far."""
        out = []
        for ev in self.events:
            m, p = ev.get("method"), ev.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append(str(p.get("exceptionDetails")))
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(str(p.get("args")))
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(str(p["entry"].get("text")))
        return out

    def screenshot(self, path: Path, width: int = 1400, height: int = 1000) -> None:
        """Save a PNG of the page (the full page height, capped at 4000 px)."""
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=width,
                  height=height, deviceScaleFactor=1, mobile=False)
        full = int(self.evaluate("document.documentElement.scrollHeight") or height)
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=width,
                  height=min(max(height, full), 4000), deviceScaleFactor=1, mobile=False)
        data = self.call("Page.captureScreenshot", session=True, format="png")["data"]
        import base64

        path.write_bytes(base64.b64decode(data))

    def close(self) -> None:
        """Close the connection."""
        self.ws.close()


@contextmanager
def chromium(binary: str) -> Iterator[Browser]:
    """Start headless Chromium with a fresh profile; yield a connected :class:`Browser`."""
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    args = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--disable-extensions", "--disable-dev-shm-usage",
            f"--user-data-dir={profile}", "--remote-debugging-port=0", "about:blank"]
    log = open(Path(profile) / "chromium.log", "wb")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=log)
    browser = None
    try:
        # Chromium writes the port it chose and the browser target's path to this file.
        port_file = Path(profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not port_file.is_file() or len(port_file.read_text().split()) < 2:
            assert proc.poll() is None, "chromium exited at start"
            assert time.monotonic() < deadline, "chromium did not open its DevTools port"
            time.sleep(0.05)
        port, path = port_file.read_text().split()[:2]
        ws_url = f"ws://127.0.0.1:{port}{path}"
        browser = Browser(ws_url)
        yield browser
    finally:
        if browser is not None:
            browser.close()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()
        shutil.rmtree(profile, ignore_errors=True)


def load_page(browser: Browser, html: Path) -> None:
    """Open a local file and wait until it has loaded."""
    browser.call("Page.navigate", session=True, url=html.resolve().as_uri())
    browser.wait_event("Page.loadEventFired")


# --- fixtures ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real ``batch run`` with overlays on 3 rendered photos and one broken file."""
    base = tmp_path_factory.mktemp("run")
    images = base / "images"
    images.mkdir()
    rng = np.random.default_rng(11)
    for k in range(3):
        scene = render_scene(BOARD, rng, size=(640, 360), difficulty=0.0, tunnels=0,
                             color="red")
        (images / f"scene_{k:02d}.jpg").write_bytes(scene.jpeg)
    (images / "broken.jpg").write_bytes(b"<script>alert(1)</script> not a jpeg")
    goal = base / "goal.json"
    goal.write_text(json.dumps({"board": "nist-atb3", "goal": {"path_mm": GOAL_PATH},
                                "cable": {"color": "auto"}}))
    out = base / "out"
    status = main(["run", str(images), "--goal", str(goal), "--out", str(out), "--overlays",
                   "--workers", "1", "-qq"])
    assert status in (0, 3)
    write_html_report(out)  # the lead's run may already have written it: write it anyway
    return out


def _needs_browser() -> str:
    if CHROMIUM is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing in CI: run .ci/install-chromium.sh")
        pytest.skip("chromium is not installed (.ci/install-chromium.sh installs it)")
    return CHROMIUM


# --- tests ---------------------------------------------------------------------------------------


def test_report_in_chromium(run_dir: Path, tmp_path: Path) -> None:
    binary = _needs_browser()
    html = run_dir / "report.html"
    n_frames = json.loads((run_dir / "run.json").read_text())["counts"]["frames"]
    with chromium(binary) as browser:
        load_page(browser, html)
        rows = browser.evaluate("document.querySelectorAll('#frames tbody tr').length")
        thumbs = browser.evaluate(
            "Array.from(document.querySelectorAll('#frames img')).filter("
            "i => i.complete && i.naturalWidth > 0).length")
        links = browser.evaluate(
            "Array.from(document.querySelectorAll('#frames a')).map(a => a.getAttribute('href'))")
        svgs = browser.evaluate("document.querySelectorAll('svg.plot').length")
        # sort by actions, descending on the second click; filter to failures
        browser.evaluate("document.querySelectorAll('#frames th')[3].click()")
        browser.evaluate("document.querySelectorAll('#frames th')[3].click()")
        first = browser.evaluate(
            "document.querySelector('#frames tbody tr').cells[3].getAttribute('data-v')")
        browser.evaluate("var s=document.getElementById('status'); s.value='decode_error';"
                         "s.dispatchEvent(new Event('change'))")
        visible = browser.evaluate(
            "Array.from(document.querySelectorAll('#frames tbody tr')).filter("
            "r => r.style.display !== 'none').length")
        alerts = browser.evaluate("document.querySelectorAll('script').length")
        browser.evaluate("var s=document.getElementById('status'); s.value='';"
                         "s.dispatchEvent(new Event('change'))")
        browser.screenshot(tmp_path / "report.png")
        errors = browser.console_errors()
    assert errors == []
    assert rows == n_frames == 4
    overlays = sorted((run_dir / "overlays").glob("*.png"))
    assert thumbs == len(overlays) > 0
    assert sorted(links) == sorted(f"overlays/{p.name}" for p in overlays)
    assert svgs == 3
    actions = [int(r["n_actions"]) for r in _report_rows(run_dir) if r["n_actions"] is not None]
    assert first is not None
    assert float(first) == max(actions)
    assert visible == 1
    assert alerts == 1  # the broken file's text is escaped, not a script
    png = (tmp_path / "report.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(png) > 10_000


def _report_rows(run_dir: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    rows: list[dict[str, Any]] = pq.read_table(run_dir / "report.parquet").to_pylist()
    return rows


def test_every_value_is_escaped(tmp_path: Path) -> None:
    evil = '<img src=x onerror="alert(1)">&"\''
    rows = [{"source": f"/data/{evil}.jpg", "frame": 0, "name": f"n{evil}", "status": evil,
             "error": evil, "current_sequence": evil, "next_action": evil},
            {"source": "/data/b.jpg", "frame": 0, "name": "b", "status": "ok", "n_actions": 2,
             "total_ms": 12.5, "detect_ms": 10.0, "encode_ms": 1.0, "plan_ms": 0.5}]
    write_table(rows, REPORT_SCHEMA, parquet_path=tmp_path / "report.parquet")
    (tmp_path / "run.json").write_text(json.dumps({"inputs": [evil], "goal": evil,
                                                   "wall_s": 1.0}))
    html = render_html(tmp_path)
    assert evil not in html
    assert "<img src=x" not in html
    assert "&lt;img src=x onerror=&quot;alert(1)&quot;&gt;&amp;&quot;&#x27;" in html
    assert html.count("<script>") == 1


def test_report_without_a_run(tmp_path: Path) -> None:
    path = write_html_report(tmp_path)
    html = path.read_text("utf-8")
    assert path == tmp_path / "report.html"
    assert '<tbody></tbody>' in html
    assert "No frames." in html


def test_no_network_references(run_dir: Path) -> None:
    html = (run_dir / "report.html").read_text("utf-8")
    assert re.search(r"(src|href)=\"(https?:)?//", html) is None
    assert "http://" not in html.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "https://" not in html
