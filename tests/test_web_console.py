"""The operator station in a real browser: headless Chromium (Debian's) driven by Playwright,
against the stack started through its launch scripts; what happened is asserted from the bag."""

from __future__ import annotations

import http.server
import json
import math
import os
import pty
import shutil
import signal
import socket
import subprocess
import threading
import time

import numpy as np
import pytest

from excavator_arm_control.tracking import JogSettings
from excavator_bags.analysis import read_messages
from excavator_common import topics
from operator_console.core import ConsoleConfig
from operator_console.keyboard import HOLD_S
from operator_console.web import BadRequest, Control, parse
from stack import REPO, Stack

NS = 1_000_000_000
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


# -- the protocol, without a browser ---------------------------------------------------------------

@pytest.mark.parametrize("text, reason", [
    ("not json", "not JSON"), ("[]", "object with op"), ('{"op": "fly"}', "object with op"),
    ('{"op": "drive", "forward": 0.1}', "must be a finite number"),
    ('{"op": "drive", "forward": 1e309, "turn": 0}', "finite"), ('{"op": "drive", "forward": 1.5, "turn": 0}', "beyond"),
    ('{"op": "drive", "forward": true, "turn": 0}', "finite number"),
    ('{"op": "drive", "forward": 1, "turn": 0, "turbo": 1}', "turbo must be true or false"),
    ('{"op": "drive", "v": 0.3, "omega": 0}', "drive takes"), ('{"op": "jog", "axes": [1, 0]}', "boom, stick, bucket"),
    ('{"op": "estop", "extra": 1}', "takes no fields"), ('{"op": "release"}', "confirm"),
    ('{"op": "mission", "waypoints": [[50, 0]]}', "outside the workspace"),
    ('{"op": "mission", "waypoints": [[1, 0], [1, 0]]}', "repeats waypoint"),
    ('{"op": "mission", "waypoints": "here"}', r"list of \[x, y\] pairs"), ("x" * 9000, "at most 8192 bytes"),
])
def test_every_browser_message_is_checked(text, reason):
    with pytest.raises(BadRequest, match=reason):
        parse(text, ConsoleConfig(), 50)


def test_a_good_message_parses_and_one_browser_has_control():
    request = parse(json.dumps({"op": "mission", "waypoints": [[1, 0], [2, 1]]}), ConsoleConfig(), 50)
    assert request.waypoints == ((1.0, 0.0), (2.0, 1.0))
    control = Control()
    control.connected(1)
    control.connected(2)
    assert control.allows(1, "drive") and not control.allows(2, "drive") and control.allows(2, "estop")
    assert control.take(2) == 1 and control.allows(2, "mission") and not control.allows(1, "mission")
    assert control.disconnected(2) and control.holder is None


# -- in Chromium, against the stack ------------------------------------------------------------------

def _poll(page, condition: str, timeout_ms: float) -> bool:
    """Whether ``condition`` (a JavaScript expression) holds in the page within ``timeout_ms``,
    asked every 20 ms. (Playwright's wait_for_function evaluates its predicate with eval, which the
    station's Content-Security-Policy forbids, as it should; evaluate goes through the debugger.)"""
    deadline = time.monotonic() + timeout_ms / 1000
    while True:
        if page.evaluate(f"!!({condition})"):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)


def _wait_for(page, stack: Stack, condition: str, timeout_ms: float = 30_000) -> None:
    """Wait until ``condition`` holds in the page; on a timeout, fail with what the page last showed
    and the tails of the logs that decide it, so that a failure says why."""
    if not _poll(page, f"(() => {{ try {{ return {condition}; }} catch (e) {{ return false; }} }})()", timeout_ms):
        frame = page.evaluate("JSON.stringify({frame: window.excavator.state.frame, "
                              "frames: window.excavator.metrics.frames})")
        logs = {name: (stack.logs / f"{name}.log").read_text().splitlines()[-5:]
                for name in ("web_console", "position_controller", "velocity_controller")
                if (stack.logs / f"{name}.log").exists()}
        raise AssertionError(f"{condition!r} did not hold within {timeout_ms / 1000:g} s; the page showed "
                             f"{frame[:3000]}; logs: {json.dumps(logs, indent=1)}") from None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _foreign_page(station_port: int, token: str) -> http.server.ThreadingHTTPServer:
    """Another site, served from another port, whose page tries the station's socket with its token."""
    page = (f"<script>const s = new WebSocket('ws://127.0.0.1:{station_port}/ws?token={token}');"
            "s.onopen = () => { window.outcome = 'open'; s.send(JSON.stringify({op: 'take_control'})); };"
            "s.onerror = () => { window.outcome = window.outcome || 'refused'; };</script>").encode()

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(page)

        def log_message(self, *args) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _speeds(bag) -> list[tuple[float, float]]:
    """(sample stamp [s], forward speed [m/s]) of the machine's pose samples."""
    return [(m.header.stamp.sec + m.header.stamp.nanosec / NS, m.twist.twist.linear.x)
            for _, _, m in read_messages(bag, {topics.machine(topics.ODOM)})]


def _stop_times(speeds, t_s: float) -> tuple[float, float]:
    """Seconds from ``t_s`` to the first sample below 0.02 m/s, and to the sample after which the
    base stays below it (the machine's velocity loop undershoots a little as it stops)."""
    after = [(t, v) for t, v in speeds if t >= t_s]
    first = next(t for t, v in after if abs(v) < 0.02) - t_s
    settled = next(t for k, (t, _) in enumerate(after) if all(abs(v) < 0.02 for _, v in after[k:k + 20])) - t_s
    return first, settled


def _drive_from_a_terminal(stack: Stack) -> tuple[float, float]:
    """``excavator-console drive`` in a pseudo-terminal: ``i`` repeated for 2 s, as a held key
    repeats, then nothing, then Ctrl-C (SIGINT); the wall times of the first and the last key."""
    master, slave = pty.openpty()
    log = stack.logs / "terminal_console.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([str(REPO / ".venv" / "bin" / "excavator-console"), "drive", "--ros-args",
                                 "--params-file", str(REPO / "config" / "excavator.yaml")],
                                env=stack.env, stdin=slave, stdout=out, stderr=subprocess.STDOUT)
    os.close(slave)
    try:
        deadline = time.monotonic() + 30
        while "u  i  o" not in log.read_text():
            assert time.monotonic() < deadline and proc.poll() is None, log.read_text()
            time.sleep(0.1)
        first = time.time()
        while time.time() < first + 2.0:
            os.write(master, b"i")
            time.sleep(0.033)
        last = time.time()
        time.sleep(2.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    text = log.read_text()
    assert "driving +0.20 m/s" in text and text.rstrip().endswith("stopped"), text
    return first, last


def _start_web_console(stack: Stack, port: int) -> tuple[subprocess.Popen[bytes], str]:
    """``excavator-console web`` beside the stack; the process and the address it printed."""
    with open(stack.logs / "web_console.log", "wb") as log:
        web = subprocess.Popen([str(REPO / ".venv" / "bin" / "excavator-console"), "web", "--port", str(port),
                                "--ros-args", "--params-file", str(REPO / "config" / "excavator.yaml")],
                               env=stack.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 30
    while "operator station: " not in (stack.logs / "web_console.log").read_text():
        assert time.monotonic() < deadline and web.poll() is None, (stack.logs / "web_console.log").read_text()
        time.sleep(0.1)
    return web, (stack.logs / "web_console.log").read_text().split("operator station: ")[1].split()[0]


def _click_map(page, x_m: float, y_m: float) -> None:
    """A click on the map at (x, y) [m], at its default view (the origin in the middle, 40 px/m)."""
    box = page.locator("#map").bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + box["width"] / 2 + 40 * x_m, box["y"] + box["height"] / 2 - 40 * y_m)


CHROMIUM_NEEDED = pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium; "
                                                              "scripts/test does it when run as root)")


@pytest.mark.integration
@CHROMIUM_NEEDED
def test_the_operator_station_in_a_browser(tmp_path):
    from playwright.sync_api import sync_playwright

    stack = Stack(tmp_path)
    port = _free_port()
    web = None
    figures: dict[str, float] = {}
    try:
        stack.start()
        web, url = _start_web_console(stack, port)
        token = url.split("token=")[1]
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            # Without the token the page only says how to get in; a page of another origin that knows
            # the token is refused too (the station's Origin check), and neither reaches the machine.
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("#locked:not([hidden])", timeout=10_000)
            assert "printed when it" in page.text_content("#locked")
            page.close()
            evil = _foreign_page(port, token)
            try:
                page = browser.new_page()
                page.goto(f"http://127.0.0.1:{evil.server_address[1]}/")
                assert _poll(page, "window.outcome !== undefined", 10_000)
                assert page.evaluate("window.outcome") == "refused"
                page.close()
            finally:
                evil.shutdown()
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(url)
            _wait_for(page, stack, "window.excavator.metrics.frames > 30 && window.excavator.state.frame.pose")
            # The station fits a 1280 x 800 screen: map, camera, e-stop, state and drive without scrolling.
            assert page.evaluate("[document.documentElement.scrollWidth, document.documentElement.scrollHeight]") \
                == [1280, 800]
            for element in ("#map", "#camera", "#estop", "#machine", "#stick"):
                box = page.locator(element).bounding_box()
                assert box is not None and box["x"] >= 0 and box["y"] >= 0 and box["x"] + box["width"] <= 1280 \
                    and box["y"] + box["height"] <= 800, (element, box)
            assert "token" not in page.url, "the token stays in the address bar"
            metrics = page.evaluate("window.excavator.metrics")
            figures["first_frame_ms"] = metrics["firstFrameAt"] - metrics["loadedAt"]
            times = np.asarray(metrics["frameTimes"])
            figures["frames_per_s"] = (len(times) - 1) * 1000 / (times[-1] - times[0])
            assert page.text_content("#control") == "you have control"
            # A second client watches: it may not drive; garbage gets its connection dropped.
            from websockets.exceptions import ConnectionClosed
            from websockets.sync.client import connect
            with connect(f"ws://127.0.0.1:{port}/ws?token={token}", origin=f"http://127.0.0.1:{port}",
                         open_timeout=10) as watcher:
                watcher.send(json.dumps({"op": "drive", "forward": 1.0, "turn": 0.0}))
                notices = [m for m in (watcher.recv(timeout=5) for _ in range(60)) if isinstance(m, str) and "notice" in m]
                assert notices and "take control first" in notices[0]
                watcher.send("{not json")
                with pytest.raises(ConnectionClosed) as closed:
                    for _ in range(100):
                        watcher.recv(timeout=5)
                assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008

            # Three waypoints placed by clicking, then sent.
            for x, y in ((1.0, 0.0), (1.5, 0.5), (2.0, 0.5)):
                _click_map(page, x, y)
            assert page.text_content("#pending") == "3 waypoint(s) placed"
            page.click("#send")
            _wait_for(page, stack, "window.excavator.state.frame.mission.state === 'running'", 10_000)
            start = page.evaluate("window.excavator.state.frame.pose")
            page.screenshot(path=str(tmp_path / "mission.png"))
            _wait_for(page, stack, "window.excavator.state.frame.mission.state === 'done'", 60_000)
            end = page.evaluate("window.excavator.state.frame.pose")
            assert np.hypot(end[0] - start[0], end[1] - start[1]) > 1.0, "the machine's marker did not move"

            # Hold Shift+W (turbo: the whole speed limit) for 2 s: the base drives forward; release: it stops.
            page.keyboard.down("Shift")
            page.keyboard.down("KeyW")
            time.sleep(2.0)
            page.screenshot(path=str(tmp_path / "driving.png"))
            page.keyboard.up("KeyW")
            page.keyboard.up("Shift")
            released = time.time()
            time.sleep(1.5)
            # Drive again, and close the page while driving.
            page.keyboard.down("KeyW")
            time.sleep(1.5)
            closed = time.time()
            page.close()
            time.sleep(1.5)
            # A second browser: the e-stop on the Space key.
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(url)
            _wait_for(page, stack, "window.excavator.metrics.frames > 5")
            # Hold Shift+R (turbo) for 1 s: the boom rises; release: it holds.
            page.keyboard.down("Shift")
            page.keyboard.down("KeyR")
            time.sleep(1.0)
            page.keyboard.up("KeyR")
            page.keyboard.up("Shift")
            time.sleep(1.5)
            terminal = _drive_from_a_terminal(stack)
            page.keyboard.press("Space")
            _wait_for(page, stack, "window.excavator.state.frame.machine.state === 'estop'", 10_000)
            page.screenshot(path=str(tmp_path / "estop.png"))
            browser.close()
    finally:
        if web is not None and web.poll() is None:
            web.terminate()
            web.wait(timeout=10)
        stack.stop()
        stack.kill_everything()

    speeds = _speeds(stack.bag)
    drives = [(m.header.stamp.sec + m.header.stamp.nanosec / NS, m.twist.linear.x)
              for _, _, m in read_messages(stack.bag, {topics.DRIVE})]
    moving = [t for t, v in drives if v > 0]
    assert moving, "no drive request reached the bag"
    held = [v for t, v in speeds if moving[0] + 1.0 < t < released - 0.2]
    assert held and min(held) > 0.25, f"the base did not drive forward while W was held: {held[:5]}"
    # The key release is the page's zero request; closing the page, the server's (at the disconnect).
    stops = [t for t, v in drives if v == 0.0]
    release_stop = next(t for t in stops if t > max(t for t in moving if t < released + 0.2))
    close_stop = next(t for t in stops if t > max(t for t in moving if t < closed + 0.2))
    figures["release_to_stop_s"], figures["release_to_settled_s"] = _stop_times(speeds, release_stop)
    figures["close_to_stop_s"], figures["close_to_settled_s"] = _stop_times(speeds, close_stop)
    # Key press to the first moving command at the machine (the bag's receive time there; the page
    # sends its first request on the key-down event).
    figures["key_to_machine_command_s"] = next(
        t / NS for _, t, m in read_messages(stack.bag, {topics.machine(topics.CMD_VEL)})
        if m.twist.linear.x > 0 and t / NS >= moving[0]) - moving[0]
    print("web console figures: " + ", ".join(f"{k} {v:.3f}" for k, v in figures.items()))
    # Below 0.02 m/s within 0.5 s and one sample (50 ms) of the key release or the page closing
    # (measured 0.29-0.35 s; once 0.57 s, when the default link's 2 % loss took a command or a
    # sample: the bound allows one more sample), and it stays there within 0.75 s (the undershoot
    # of the machine's velocity loop).
    for event in ("release", "close"):
        assert figures[f"{event}_to_stop_s"] <= 0.6 and figures[f"{event}_to_settled_s"] <= 0.8, figures
    assert figures["frames_per_s"] > 10.0
    status = [{kv.key: kv.value for kv in m.status[0].values} for _, _, m in read_messages(stack.bag, {topics.BASE_STATUS})]
    assert any(v["state"] == "estop" for v in status), "the machine never latched the e-stop"
    # The arm: the boom angle at the machine rose while R was held, and holds after the release.
    boom = [(m.header.stamp.sec + m.header.stamp.nanosec / NS, m.position[0])
            for _, _, m in read_messages(stack.bag, {topics.machine(topics.JOINT_STATES)})]
    jogs = [(m.header.stamp.sec + m.header.stamp.nanosec / NS, m.velocity[0])
            for _, _, m in read_messages(stack.bag, {topics.remote(topics.ARM_JOG)})]
    # On a loaded machine the page's requests can come late (the 0.2 s deadman then pauses the jog;
    # in one full-suite run the page sent none for 0.81 s of the 1 s held) and the boom lags its
    # reference: its rise is taken 1 s after the release, its hold after that, and it is compared
    # with what the requests that came asked for (each one's rate until the next or the deadman).
    jog_start = next(t for t, r in jogs if r > 0)
    at = lambda t: min(boom, key=lambda b: abs(b[0] - t))[1]
    jog_stop = next(t for t, r in jogs if t > max(t for t, r in jogs if r > 0) and r == 0.0)
    figures["boom_rise_rad"] = at(jog_stop + 1.0) - at(jog_start)
    deadman_s = JogSettings().deadman_s
    figures["boom_jogged_rad"] = sum(r * min(t1 - t0, deadman_s) for (t0, r), (t1, _) in zip(jogs, jogs[1:]) if r > 0)
    figures["boom_drift_after_release_rad"] = max(abs(at(jog_stop + dt) - at(jog_stop + 1.0)) for dt in (1.2, 1.4))
    # The terminal: i held (as a terminal repeats it) drove forward; its stop came HOLD_S after the last key.
    t_first, t_last = terminal
    driven = [v for t, v in speeds if t_first + 1.0 < t < t_last]
    stop_request = next(t for t, v in drives if v == 0.0 and t > t_last)
    figures["terminal_last_key_to_stop_request_s"] = stop_request - t_last
    figures["terminal_stop_request_to_stop_s"] = _stop_times(speeds, stop_request)[0]
    print("operator station figures: " + ", ".join(f"{k} {v:.3f}" for k, v in figures.items()))
    assert figures["boom_jogged_rad"] > 0.05, "the page hardly jogged the boom"     # 0.2 rad at 0.2 rad/s for 1 s
    assert figures["boom_rise_rad"] > 0.3 * figures["boom_jogged_rad"] and figures["boom_drift_after_release_rad"] < 0.01
    assert driven and min(driven) > 0.15, f"the terminal did not drive the base: {driven[:5]}"
    assert figures["terminal_last_key_to_stop_request_s"] <= HOLD_S + 0.1
    assert figures["terminal_stop_request_to_stop_s"] <= 0.7       # measured 0.31-0.55 s
    log = (stack.logs / "web_console.log").read_text()
    assert "sent a bad message and is disconnected: not JSON" in log
    missions = list(read_messages(stack.bag, {topics.MISSION}))
    assert [len(m.poses) for _, _, m in missions][:1] == [3]


# A gamepad for the page: navigator.getGamepads returns it while connected; its rumble actuator
# records every effect. Tests set its buttons and axes and connect or disconnect it.
FAKE_GAMEPAD = """
(() => {
  const button = () => ({ pressed: false, touched: false, value: 0 });
  const pad = { id: "Test pad (STANDARD GAMEPAD)", index: 0, connected: false, mapping: "standard", timestamp: 0,
                axes: [0, 0, 0, 0], buttons: Array.from({ length: 17 }, button), effects: [],
                vibrationActuator: {
                  playEffect(type, p) {
                    pad.effects.push({ at: performance.timeOrigin + performance.now(), type, strength: p.strongMagnitude });
                    return Promise.resolve("complete");
                  },
                  reset() {
                    pad.effects.push({ at: performance.timeOrigin + performance.now(), type: "reset", strength: 0 });
                    return Promise.resolve("complete");
                  } } };
  navigator.getGamepads = () => [pad.connected ? pad : null, null, null, null];
  const announce = (name) => { const e = new Event(name); e.gamepad = pad; window.dispatchEvent(e); };
  window.testPad = {
    pad,
    connect() { pad.connected = true; announce("gamepadconnected"); },
    disconnect() { pad.connected = false; announce("gamepaddisconnected"); },
    set(buttons, axes) {
      Object.entries(buttons).forEach(([i, on]) => { pad.buttons[i].pressed = on; pad.buttons[i].value = on ? 1 : 0; });
      if (axes) pad.axes = axes;
    },
  };
})();
"""


def _epoch_ms() -> float:
    return time.time() * 1000.0


@pytest.mark.integration
@CHROMIUM_NEEDED
def test_camera_stale_view_and_gamepad_in_a_browser(tmp_path):
    from playwright.sync_api import sync_playwright

    stack = Stack(tmp_path)
    port = _free_port()
    web = None
    marks: dict[str, float] = {}
    try:
        stack.start()
        web, url = _start_web_console(stack, port)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.add_init_script(FAKE_GAMEPAD)
            page.goto(url)
            # The camera's frames come through and are shown with their age and rate.
            _wait_for(page, stack, "window.excavator.metrics.camera.frames > 20 && window.excavator.state.stale === null")
            assert "frames/s" in page.text_content("#camera-fps") and "ms old" in page.text_content("#age-camera")
            still = page.locator("#camera").screenshot()
            page.evaluate("window.testPad.connect()")
            assert "gamepad" in page.text_content("#pad-state")
            page.click("#dig")                          # the arm moves: the view changes; the pad feels the soil
            marks["dig"] = _epoch_ms()
            time.sleep(3.0)
            assert page.locator("#camera").screenshot() != still, "the camera view did not change while the arm moved"
            _wait_for(page, stack, "window.excavator.state.frame.arm_status.state === 'done'", 60_000)
            marks["dig_done"] = _epoch_ms()
            frames_shown = page.evaluate("window.excavator.metrics.camera.frames")

            # The stick deflected without the enable button: nothing moves.
            page.evaluate("window.testPad.set({}, [0, -1, 0, 0])")
            marks["deflected"] = _epoch_ms()
            time.sleep(1.0)
            # LB held: the base drives; LB released (stick still deflected): it stops.
            marks["enabled"] = _epoch_ms()            # before: the page may send its first drive before evaluate returns
            page.evaluate("window.testPad.set({4: true})")
            time.sleep(2.0)
            page.evaluate("window.testPad.set({4: false})")
            marks["released"] = _epoch_ms()
            time.sleep(1.5)
            # Driving again, then the pad disconnects: it stops.
            page.evaluate("window.testPad.set({4: true})")
            time.sleep(1.5)
            page.evaluate("window.testPad.disconnect()")
            marks["disconnected"] = _epoch_ms()
            time.sleep(1.5)

            # The link freezes (the emulator stopped): stale within 0.6 s, and no driving meanwhile.
            page.evaluate("window.testPad.connect(); window.testPad.set({4: true}, [0, 0, 0, 0])")
            time.sleep(0.5)
            emulator = stack.node_pid("network_emulator")
            marks["frozen"] = _epoch_ms()
            os.kill(emulator, signal.SIGSTOP)
            try:
                _wait_for(page, stack, "window.excavator.state.stale !== null", 5_000)
                # The camera's frames are further apart than the pose's, so its view may be the first
                # to go stale; the pose follows within its own period.
                _wait_for(page, stack, "String(window.excavator.state.stale).startsWith('no data from the machine for')",
                          2_000)
                page.screenshot(path=str(tmp_path / "stale.png"))
                assert "no data from the machine for" in page.text_content("#stale-banner")
                page.evaluate("window.testPad.set({4: true}, [0, -1, 0, 0])")     # tries to drive while stale
                time.sleep(1.0)
            finally:
                marks["resumed"] = _epoch_ms()
                os.kill(emulator, signal.SIGCONT)
            _wait_for(page, stack, "window.excavator.state.stale === null", 5_000)
            page.evaluate("window.testPad.set({4: false}, [0, 0, 0, 0])")
            time.sleep(0.5)
            metrics = page.evaluate("window.excavator.metrics")
            effects = page.evaluate("window.testPad.pad.effects")
            browser.close()
    finally:
        if web is not None and web.poll() is None:
            web.terminate()
            web.wait(timeout=10)
        stack.stop()
        stack.kill_everything()

    figures: dict[str, float] = {}
    changes = metrics["staleChanges"]
    went_stale = next(c["at"] for c in changes if c["stale"] and c["at"] > marks["frozen"])
    cleared = next(c["at"] for c in changes if not c["stale"] and c["at"] > marks["resumed"])
    figures["stale_after_freeze_s"] = (went_stale - marks["frozen"]) / 1000
    figures["clear_after_resume_s"] = (cleared - marks["resumed"]) / 1000
    # While stale the page sent no request to move, though the pad asked for one.
    assert not [d for d in metrics["drives"] if went_stale < d["at"] < cleared and d["forward"] != 0], metrics["drives"]

    drives = [(t / 1e6, m.twist.linear.x) for _, t, m in read_messages(stack.bag, {topics.DRIVE})]
    moving = [t for t, v in drives if v > 0]
    assert not [t for t in moving if marks["deflected"] < t < marks["enabled"]], "drove without the enable button"
    assert [t for t in moving if marks["enabled"] < t < marks["released"]], "did not drive with the enable button held"
    speeds = _speeds(stack.bag)
    for event in ("released", "disconnected"):
        figures[f"{event}_to_stop_s"] = _stop_times(speeds, marks[event] / 1000)[0]
    held = [v for t, v in speeds if marks["enabled"] / 1000 + 1.0 < t < marks["released"] / 1000 - 0.2]
    assert held and min(held) > 0.15, f"the base did not drive while LB was held: {held[:5]}"

    # The rumble follows the soil's force on the bucket, as it came through to the remote side.
    contact = [(t / 1e6, math.hypot(m.wrench.force.x, m.wrench.force.z))
               for _, t, m in read_messages(stack.bag, {topics.remote(topics.BUCKET_WRENCH)})
               if marks["dig"] < t / 1e6 < marks["dig_done"]]
    strength_at = lambda t: next((e["strength"] for e in reversed(effects) if e["at"] <= t), 0.0)
    touching = [t for t, f in contact if f > 500.0]
    free = [t for t, f in contact if f == 0.0]
    assert touching and free, "the dig cycle never touched the soil, or never left it"
    figures["rumble_in_contact"] = sum(strength_at(t + 300) > 0 for t in touching) / len(touching)
    figures["rumble_out_of_contact"] = sum(strength_at(t + 300) > 0 for t in free) / len(free)
    figures["rumble_max"] = max(e["strength"] for e in effects)
    print("station figures: " + ", ".join(f"{k} {v:.3f}" for k, v in figures.items()))
    assert figures["stale_after_freeze_s"] <= 0.6 and figures["clear_after_resume_s"] <= 0.5, figures
    assert figures["released_to_stop_s"] <= 0.6 and figures["disconnected_to_stop_s"] <= 0.6, figures
    assert figures["rumble_in_contact"] > 0.9 and figures["rumble_out_of_contact"] < 0.1, figures
    assert 0.3 < figures["rumble_max"] <= 1.0
    # Every frame the page showed came through the link; the bag holds both sides.
    sent = len(list(read_messages(stack.bag, {topics.machine(topics.CAMERA_IMAGE)})))
    delivered = len(list(read_messages(stack.bag, {topics.remote(topics.CAMERA_IMAGE)})))
    assert 0 < frames_shown <= delivered <= sent
