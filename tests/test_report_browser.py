"""The campaign page in a real browser: headless Chromium, driven over the DevTools protocol.

A tiny campaign runs in a temporary folder; Chromium opens its ``reports/index.html`` from disk,
and the test asks the page itself whether every image decoded (``naturalWidth > 0``) and checks
that every ``href``/``src`` resolves to a file that exists. The DevTools websocket is spoken with
the standard library (a small client below), so the test needs no Python package beyond pytest.

Chromium is Debian's package (``.ci/install-chromium.sh``); without it the test is skipped, or
fails when ``MOTONAV_REQUIRE_BROWSER=1`` (for CI, where the browser must be there).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest
from _campaigns import SHARED_TINY, shared_campaign

ROOT = Path(__file__).resolve().parents[1]
# The flags a CI container needs (root, no GPU, closed network)
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--no-default-browser-check",
    "--disable-extensions",
    "--mute-audio",
    "--window-size=1280,1600",
    "--remote-debugging-address=127.0.0.1",
    "--remote-debugging-port=0",  # Chromium picks a port and writes it to DevToolsActivePort
]
PAGE_STATE = """(() => {
  const attr = e => e.hasAttribute('href') ? 'href' : 'src';
  return JSON.stringify({
    href: location.href,
    title: document.title,
    tables: document.querySelectorAll('table').length,
    images: Array.from(document.images).map(i => ({
      src: i.getAttribute('src'), url: i.currentSrc || i.src, complete: i.complete,
      width: i.naturalWidth, height: i.naturalHeight})),
    refs: Array.from(document.querySelectorAll('[href],[src]')).map(e => ({
      tag: e.tagName, attr: attr(e), value: e.getAttribute(attr(e)),
      url: new URL(e.getAttribute(attr(e)), document.baseURI).href})),
  });
})()"""

pytestmark = pytest.mark.e2e


def find_chromium() -> str | None:
    for name in (os.environ.get("MOTONAV_CHROMIUM"), "chromium", "chromium-browser"):
        if name and (path := shutil.which(name)):
            return path
    return None


class DevTools:
    """The smallest websocket client that speaks CDP: text frames, masked, one request at a time."""

    def __init__(self, ws_url: str, timeout: float = 30.0) -> None:
        u = urllib.parse.urlsplit(ws_url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("DevTools closed the connection during the handshake")
            self.buf += chunk
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise ConnectionError(f"DevTools refused the websocket: {head[:200]!r}")
        self.next_id = 0

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("DevTools closed the connection")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _send_frame(self, opcode: int, payload: bytes) -> None:
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def _recv_message(self) -> str:
        parts = []
        while True:
            b0, b1 = self._read(2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                (n,) = struct.unpack(">H", self._read(2))
            elif n == 127:
                (n,) = struct.unpack(">Q", self._read(8))
            mask = self._read(4) if b1 & 0x80 else None
            data = self._read(n)
            if mask:
                data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
            if opcode == 0x8:
                raise ConnectionError("DevTools closed the websocket")
            if opcode == 0x9:
                self._send_frame(0xA, data)  # pong
                continue
            if opcode in (0x0, 0x1, 0x2):
                parts.append(data)
                if b0 & 0x80:
                    return b"".join(parts).decode()

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        msg_id = self.next_id
        self._send_frame(
            0x1, json.dumps({"id": msg_id, "method": method, "params": params}).encode()
        )
        while True:
            msg = json.loads(self._recv_message())
            if msg.get("id") == msg_id:  # events (no id) are not needed here
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg["result"]

    def evaluate(self, expression: str):
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"page script failed: {res['exceptionDetails']}")
        return res["result"].get("value")

    def close(self) -> None:
        self.sock.close()


@pytest.fixture(scope="module")
def chromium() -> str:
    path = find_chromium()
    if path is None:
        reason = (
            "Chromium not found (install it with .ci/install-chromium.sh, or set MOTONAV_CHROMIUM)"
        )
        if os.environ.get("MOTONAV_REQUIRE_BROWSER") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    return path


@pytest.fixture(scope="module")
def campaign(chromium, tmp_path_factory) -> Path:
    # The session's shared tiny campaign (tests/_campaigns.py), which the archive test reads too.
    return shared_campaign(tmp_path_factory)


def load(client: DevTools, path: Path) -> str:
    """Open a file in the tab and wait until it and every image in it loaded (or failed)."""
    url = path.resolve().as_uri()
    client.call("Page.navigate", url=url)
    deadline = time.monotonic() + 60
    # readyState 'complete' comes after the load event, i.e. after every image loaded or failed
    while client.evaluate("location.href + ' ' + document.readyState") != f"{url} complete":
        if time.monotonic() > deadline:
            pytest.fail(f"the page did not finish loading within 60 s: {url}")
        time.sleep(0.05)
    return url


@pytest.fixture(scope="module")
def browser(chromium, tmp_path_factory):
    """A headless Chromium of our own, and a DevTools client on its tab."""
    profile = tmp_path_factory.mktemp("chromium-profile")
    proc = subprocess.Popen(
        [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    client = None
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.is_file() and port_file.read_text().strip()):
            if proc.poll() is not None:
                pytest.fail(f"Chromium exited ({proc.returncode}): {proc.stderr.read()[-2000:]!r}")
            if time.monotonic() > deadline:
                pytest.fail("Chromium did not open its DevTools port within 60 s")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        no_proxy = urllib.request.build_opener(urllib.request.ProxyHandler({}))
        with no_proxy.open(f"http://127.0.0.1:{port}/json/list", timeout=30) as r:
            targets = json.loads(r.read())
        client = DevTools(next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page"))
        client.call("Page.enable")
        yield client
    finally:
        if client is not None:
            client.close()
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the process group of the Chromium we started
            proc.wait(timeout=15)


def page_state(client: DevTools) -> dict:
    return json.loads(client.evaluate(PAGE_STATE))


def broken_images(state: dict) -> list[dict]:
    return [
        i for i in state["images"] if not (i["complete"] and i["width"] > 0 and i["height"] > 0)
    ]


def broken_links(state: dict) -> list[str]:
    """Every href/src on the page that does not resolve to an existing file."""
    missing = []
    for ref in state["refs"]:
        target = urllib.parse.urlsplit(ref["url"])
        if target.scheme in ("http", "https", "mailto", "data") or ref["value"].startswith("#"):
            continue  # nothing on disk to check (the report links to no outside page today)
        path = Path(urllib.parse.unquote(target.path))
        if target.scheme != "file" or not path.exists():
            missing.append(f"<{ref['tag'].lower()} {ref['attr']}='{ref['value']}'> -> {ref['url']}")
    return missing


def test_every_figure_loads(browser, campaign):
    url = load(browser, campaign / "reports" / "index.html")
    state = page_state(browser)
    assert state["href"] == url and SHARED_TINY["campaign"]["name"] in state["title"]
    assert state["tables"] >= 2  # metrics and best λ
    srcs = {i["src"] for i in state["images"]}
    assert {"a/paths.png", "b/paths.png", "sweep_lambda.png"} <= srcs, srcs
    assert not broken_images(state), f"figures that did not load: {broken_images(state)}"


def test_no_link_is_broken(browser, campaign):
    load(browser, campaign / "reports" / "index.html")
    state = page_state(browser)
    assert state["refs"], "the page has no href or src at all"
    assert not broken_links(state), "broken links: " + "; ".join(broken_links(state))


def test_every_report_figure_is_on_the_page(browser, campaign):
    """Every PNG the workflow wrote under reports/ is shown on the campaign page."""
    load(browser, campaign / "reports" / "index.html")
    shown = {
        Path(urllib.parse.unquote(urllib.parse.urlsplit(i["url"]).path)).resolve()
        for i in page_state(browser)["images"]
    }
    written = {p.resolve() for p in (campaign / "reports").rglob("*.png")}
    assert written - shown == set(), f"figures not on the page: {sorted(written - shown)}"


def test_page_renders_to_a_screenshot(browser, campaign, tmp_path):
    load(browser, campaign / "reports" / "index.html")
    shot = browser.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)
    png = base64.b64decode(shot["data"])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    (tmp_path / "index.png").write_bytes(png)


def test_the_checks_catch_a_broken_page(browser, campaign, tmp_path):
    """The same checks on a page with a missing figure, a corrupt one and a dead link."""
    shutil.copy(campaign / "reports" / "sweep_lambda.png", tmp_path / "good.png")
    (tmp_path / "corrupt.png").write_bytes(b"not a png")
    (tmp_path / "bad.html").write_text(
        "<!DOCTYPE html><html><body><img src='good.png'><img src='missing.png'>"
        "<img src='corrupt.png'><a href='nowhere.html'>x</a><a href='#top'>top</a></body></html>"
    )
    load(browser, tmp_path / "bad.html")
    state = page_state(browser)
    assert sorted(i["src"] for i in broken_images(state)) == ["corrupt.png", "missing.png"]
    bad = broken_links(state)
    assert len(bad) == 2 and any("missing.png" in b for b in bad)
    assert any("nowhere.html" in b for b in bad)
