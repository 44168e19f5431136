"""``ppcdm view`` in a real browser: Debian's chromium, headless, driven by playwright (pointed at
/usr/bin/chromium; no browser download), against a demo daemon with its emulated rig.

One run, in order: the view starts before the daemon (the page says the daemon is not running,
then follows it when it comes up), the page loads with no console errors, θ changes over time,
a drive emergency injected into the emulated rig shows as a state change and its cause within
1 s of the daemon's transition, reset / arm / stop are refused without the token (and with a
wrong one) and work with it, each behind its confirmation; a read-only view hides and refuses
them. The screenshot for the docs goes to docs/img/view.png. Tier ``-m browser`` (.ci/run).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from daemon_harness import REPO, DaemonProcess, demo_config, write_config

pytestmark = pytest.mark.browser

CHROMIUM = "/usr/bin/chromium"
# the page's CSP has no 'unsafe-eval': every wait_for_function below is a function, not a
# string expression (which playwright would eval in the page)
# what the machine's closed network and running as root need (no sandbox as root, no calls home)
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
EMERGENCY_AT_S = 16.0  # plant time: after the page has loaded, followed the daemon and measured
QUIET_WINDOW_S = 5.0  # the tick -> page delay is measured over this long, before the fault
SCREENSHOT = REPO / "docs" / "img" / "view.png"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _scenario(tmp_path: Path) -> str:
    """``push`` on a still ship without its push, drive 2 raising an emergency for 0.3 s."""
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "push.yaml").read_text())
    doc.pop("push", None)
    doc["device_faults"] = [
        {"kind": "emergency", "node": 2, "start_s": EMERGENCY_AT_S, "duration_s": 0.3}
    ]
    doc["duration_s"] = 600.0
    path = tmp_path / "emergency.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


class View:
    """``ppcdm view`` as a process; ``url`` carries the token it printed. *source*: the
    daemon's socket (``--socket``), or a recording directory to play."""

    def __init__(self, source: Path, tmp_path: Path, *extra: str, recording: bool = False) -> None:
        self.port = _free_port()
        what = [str(source)] if recording else ["--socket", str(source)]
        self.proc = subprocess.Popen(
            [
                *(sys.executable, "-m", "ppcdm_ctrl.cli", "view", *what),
                *("--listen", f"127.0.0.1:{self.port}", *extra),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, "XDG_RUNTIME_DIR": str(tmp_path)},
        )
        first = self.proc.stdout.readline()
        assert first.startswith("ppcdm view: http://"), first + self.proc.stdout.read()
        self.url = first.split("ppcdm view: ", 1)[1].split()[0]
        self.token = self.url.split("#token=", 1)[1] if "#token=" in self.url else None

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)


@pytest.fixture
def browser():
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium chromium-driver")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("playwright is not installed: pip install -e '.[browser]'")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def _watch_console(page) -> list[str]:
    problems: list[str] = []
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    return problems


def _command(page, name: str, token: str | None) -> str:
    """Click *name*, confirm it, and wait for its outcome; the outcome's text."""
    page.fill("#token", token or "")
    page.dispatch_event("#token", "change")
    page.evaluate("document.getElementById('cmd-outcome').textContent = ''")
    page.click(f"#cmd-{name}")
    assert page.is_visible("#confirm") and name in page.text_content("#confirm-yes").lower()
    page.click("#confirm-yes")
    page.wait_for_function(
        "() => { const s = document.getElementById('cmd-outcome').textContent;"
        " return s.includes('done') || s.includes('refused'); }",
        timeout=40_000,
    )
    return page.text_content("#cmd-outcome")


def _wait_state(page, state: str, timeout_s: float) -> None:
    page.wait_for_function(
        f"() => document.getElementById('state').textContent === {json.dumps(state)}",
        timeout=timeout_s * 1000,
    )


def test_the_live_view_in_chromium(tmp_path, browser):
    sock = tmp_path / "status.sock"
    cfg = demo_config(tmp_path, duration_s=None, autostart=True)
    cfg["plant"]["scenario"] = _scenario(tmp_path)
    config = write_config(tmp_path / "rig.yaml", cfg)
    view = View(sock, tmp_path)
    daemon = None
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1250})
        problems = _watch_console(page)
        page.goto(view.url)
        # no daemon yet: the page says so
        page.wait_for_selector("#banner:not([hidden])", timeout=10_000)
        assert "Daemon not running" in page.text_content("#banner")
        assert "#token" not in page.url  # the token left the address bar
        daemon = DaemonProcess(config, notify_socket=tmp_path / "notify")
        _wait_state(page, "ACTIVE", 90.0)  # followed once it came up
        page.wait_for_selector("#banner[hidden]", state="attached", timeout=10_000)

        assert problems == [], problems  # loaded and following: no console error at all

        # theta changes over time
        seen = set()
        for _ in range(10):
            seen.add((page.text_content("#theta-x"), page.text_content("#theta-y")))
            time.sleep(0.1)
        assert len(seen) >= 3, seen
        n0 = page.evaluate("window.ppcdmView.ticks.length")
        time.sleep(0.5)
        assert page.evaluate("window.ppcdmView.ticks.length") > n0
        # tick -> page over a quiet window: the tick's time in the stream (its wall-clock
        # instant) against the message's arrival in the page (the same host's clock)
        page.evaluate("window.ppcdmView.delays.length = 0")
        time.sleep(QUIET_WINDOW_S)
        delays = sorted(page.evaluate("window.ppcdmView.delays"))
        assert len(delays) > 10 * QUIET_WINDOW_S, len(delays)
        p50, p99 = delays[len(delays) // 2], delays[int(0.99 * len(delays))]
        print(f"tick -> page: {len(delays)} ticks, p50 {p50 * 1e3:.1f} ms, p99 {p99 * 1e3:.1f} ms")
        assert p50 < 0.1, delays

        # the emergency: the page's first FAULT/SAFE vs the daemon's transition time
        page.evaluate(
            """() => { const el = document.getElementById('state');
              new MutationObserver(() => {
                if (!window.faultSeenAt && ['FAULT', 'SAFE'].includes(el.textContent))
                  window.faultSeenAt = Date.now() / 1000;
              }).observe(el, {childList: true, characterData: true, subtree: true}); }"""
        )
        _wait_state(page, "SAFE", 60.0)
        seen_at = page.evaluate("window.faultSeenAt")
        fault = page.evaluate(
            "window.ppcdmView.events.find(e => e.kind === 'transition'"
            " && ['FAULT', 'SAFE'].includes(e.target))"
        )
        delay_s = seen_at - fault["wall_s"]
        assert 0.0 <= delay_s < 1.0, (delay_s, fault)
        page.wait_for_function(
            "() => document.getElementById('latched').textContent.includes('LATCHED')",
            timeout=5_000,
        )
        assert "emergency" in page.text_content("#cause").lower()
        assert "emergency" in page.text_content("#events").lower()

        # without the token, with a wrong one: refused, and nothing changes
        assert "wrong or missing token" in _command(page, "reset", None)
        assert "wrong or missing token" in _command(page, "reset", view.token[:-2] + "xx")
        assert "wrong or missing token" in _command(page, "arm", None)
        assert page.text_content("#state") == "SAFE"
        # cancelled: nothing sent
        page.click("#cmd-stop")
        page.click("#confirm-no")
        assert not page.is_visible("#confirm")

        # with it: reset, arm, stop
        out = _command(page, "reset", view.token)
        assert "reset: done" in out and "latch cleared" in out, out
        _wait_state(page, "IDLE", 10.0)
        out = _command(page, "arm", view.token)
        assert "arm: done" in out, out
        _wait_state(page, "ACTIVE", 20.0)
        time.sleep(3.0)  # a few seconds of data for the screenshot
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOT), full_page=True)
        out = _command(page, "stop", view.token)
        assert "stop: done" in out and "drives disabled" in out, out
        _wait_state(page, "IDLE", 10.0)
        events = page.text_content("#events")
        assert "stop by" in events and "arm by" in events and "reset by" in events

        print(f"fault transition -> page: {delay_s * 1e3:.0f} ms")
        # since: only the three refused commands' 403s (chromium logs every 4xx as an error)
        assert len(problems) == 3 and all("403" in p for p in problems), problems
        page.close()
    finally:
        view.close()
        if daemon is not None:
            daemon.proc.terminate()  # a clean stop: the recording is complete
            daemon.wait(60.0)
            daemon.close()

    # the same run, played back from its recording through the same page
    played = View(tmp_path / "rec", tmp_path, recording=True)
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1250})
        problems = _watch_console(page)
        page.goto(played.url)
        page.wait_for_selector("#playback:not([hidden])", timeout=10_000)
        assert page.is_hidden("#commands")
        first = page.text_content("#pb-time")
        page.select_option("#pb-speed", "10")
        page.wait_for_function(
            f"() => document.getElementById('pb-time').textContent !== {json.dumps(first)}",
            timeout=10_000,
        )
        page.evaluate(
            "() => { const s = document.getElementById('pb-slider'); s.value = '1000';"
            " s.dispatchEvent(new Event('change')); }"
        )
        _wait_state(page, "IDLE", 10.0)  # where the run ended: stopped
        events = page.text_content("#events")
        assert "FAULT" in events and "SAFE" in events and "emergency" in events.lower(), events
        assert problems == [], problems
        page.close()
    finally:
        played.close()


def test_a_read_only_view_hides_and_refuses_the_commands(tmp_path, browser):
    view = View(tmp_path / "none.sock", tmp_path, "--read-only")
    try:
        assert view.token is None
        page = browser.new_page()
        problems = _watch_console(page)
        page.goto(view.url)
        page.wait_for_selector("#banner:not([hidden])", timeout=10_000)
        page.wait_for_function("() => document.getElementById('commands').hidden", timeout=10_000)
        answer = page.evaluate(
            """async () => { const r = await fetch('/api/command/stop', {method: 'POST',
                 headers: {'X-PPCDM-Token': 'anything'}}); return [r.status, await r.json()]; }"""
        )
        assert answer[0] == 403 and "read-only" in answer[1]["message"]
        # the refusal's 403 is the one console error a refused fetch logs
        assert all("403" in p for p in problems), problems
        page.close()
    finally:
        view.close()
