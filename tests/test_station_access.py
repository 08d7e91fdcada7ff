"""Only the operator gets into the station: Host, Origin and token checks, before any upgrade."""

from __future__ import annotations

import base64
import os
import socket
import ssl
import subprocess
import time

import pytest

from excavator_common import topics
from operator_console.access import AccessError, StationAccess, read_token, station_access
from stack import REPO

TOKEN = "s3cret-token-for-tests_0123456789"
PORT = 8123


def _own(port: int = PORT) -> dict[str, str]:
    return {"Host": f"127.0.0.1:{port}", "Origin": f"http://127.0.0.1:{port}"}


@pytest.mark.parametrize("headers, path, reason", [
    ({"Host": f"127.0.0.1:{PORT}", "Origin": "http://evil.example"}, f"/ws?token={TOKEN}", "not the station's own page"),
    ({"Host": f"evil.example:{PORT}", "Origin": f"http://evil.example:{PORT}"}, f"/ws?token={TOKEN}",
     "not an address this station serves"),
    ({"Host": f"127.0.0.1:{PORT + 1}", "Origin": f"http://127.0.0.1:{PORT + 1}"}, f"/ws?token={TOKEN}",
     "not an address"),
    ({"Host": f"127.0.0.1:{PORT}", "Origin": f"https://127.0.0.1:{PORT}"}, f"/ws?token={TOKEN}", "not the station's own"),
    ({"Host": f"127.0.0.1:{PORT}", "Origin": "null"}, f"/ws?token={TOKEN}", "not the station's own"),
    ({"Host": f"127.0.0.1:{PORT}"}, f"/ws?token={TOKEN}", "no Origin header"),
    ({"Origin": f"http://127.0.0.1:{PORT}"}, f"/ws?token={TOKEN}", "no Host header"),
    (_own(), "/ws", "no token"),
    (_own(), "/ws?token=guess", "wrong token"),
    (_own(), f"/ws?token={TOKEN}x", "wrong token"),
    (_own(), f"/ws?token={TOKEN}&token={TOKEN}", "wrong token"),
])
def test_a_foreign_page_host_or_token_is_refused(headers, path, reason):
    access = StationAccess(TOKEN, PORT)
    refusal = access.refuse_socket(path, headers)
    assert refusal is not None and reason in refusal


@pytest.mark.parametrize("host", [f"127.0.0.1:{PORT}", f"localhost:{PORT}", f"LOCALHOST:{PORT}", f"[::1]:{PORT}"])
def test_the_stations_own_page_gets_in_under_every_local_name(host):
    access = StationAccess(TOKEN, PORT)
    assert access.refuse_socket(f"/ws?token={TOKEN}", {"Host": host, "Origin": f"http://{host}"}) is None
    assert access.refuse_host(host) is None


def test_a_proxy_origin_and_tls_are_accepted_only_as_configured():
    proxied = StationAccess(TOKEN, PORT, allow_origins=("https://station.example.org",))
    headers = {"Host": "station.example.org", "Origin": "https://station.example.org"}
    assert proxied.refuse_socket(f"/ws?token={TOKEN}", headers) is None
    assert StationAccess(TOKEN, PORT).refuse_socket(f"/ws?token={TOKEN}", headers) is not None
    tls = StationAccess(TOKEN, PORT, tls=True)
    assert tls.url() == f"https://127.0.0.1:{PORT}/?token={TOKEN}"
    assert tls.refuse_socket(f"/ws?token={TOKEN}", {"Host": f"127.0.0.1:{PORT}",
                                                    "Origin": f"https://127.0.0.1:{PORT}"}) is None
    assert tls.refuse_socket(f"/ws?token={TOKEN}", _own()) is not None      # the http page of a TLS station
    named = StationAccess(TOKEN, PORT, host="station.lan")
    assert named.refuse_host(f"station.lan:{PORT}") is None and named.refuse_host(f"other.lan:{PORT}") is not None
    with pytest.raises(AccessError, match="not an origin"):
        StationAccess(TOKEN, PORT, allow_origins=("station.example.org",))


def test_tokens_are_fresh_at_every_start_and_a_token_file_is_checked(tmp_path):
    first, _ = station_access(PORT)
    second, _ = station_access(PORT)
    assert first.token != second.token and len(first.token) >= 40
    missing = tmp_path / "none"
    with pytest.raises(AccessError, match="cannot read it"):
        read_token(missing)
    short = tmp_path / "short"
    short.write_text("abc\n")
    with pytest.raises(AccessError, match="16-256 characters"):
        read_token(short)
    good = tmp_path / "token"
    good.write_text(TOKEN + "\n")
    good.chmod(0o600)
    assert read_token(good) == (TOKEN, None)
    good.chmod(0o644)
    access, warnings = station_access(PORT, token_file=good)
    assert access.token == TOKEN and any("readable by other users" in w for w in warnings)
    _, warnings = station_access(PORT, host="0.0.0.0", token_file=good)
    assert any("without TLS" in w for w in warnings)


# -- the running station, raw handshakes ---------------------------------------------------------------

def _handshake(port: int, path: str, headers: dict[str, str], tls: bool = False) -> tuple[int, str]:
    """A WebSocket upgrade request with exactly these headers; the response's status and body."""
    raw = socket.create_connection(("127.0.0.1", port), timeout=5)
    sock: socket.socket = raw
    if tls:
        context = ssl.create_default_context()
        context.check_hostname, context.verify_mode = False, ssl.CERT_NONE
        sock = context.wrap_socket(raw)
    key = base64.b64encode(os.urandom(16)).decode()
    lines = [f"GET {path} HTTP/1.1", "Upgrade: websocket", "Connection: Upgrade", f"Sec-WebSocket-Key: {key}",
             "Sec-WebSocket-Version: 13", *(f"{k}: {v}" for k, v in headers.items())]
    with sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(4096)
            if not chunk:
                break
            data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        status = int(head.split(b" ")[1])
        length = next((int(line.split(b":")[1]) for line in head.split(b"\r\n") if line.lower().startswith(
            b"content-length")), 0)
        while len(body) < length:
            chunk = sock.recv(4096)
            if not chunk:
                break
            body += chunk
    return status, body.decode(errors="replace")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start_station(env, log_path, *args: str) -> tuple[subprocess.Popen[bytes], str]:
    """``excavator-console web ARGS``; the process and the address it printed."""
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([str(REPO / ".venv" / "bin" / "excavator-console"), "web", *args, "--ros-args",
                                 "--params-file", str(REPO / "config" / "excavator.yaml")],
                                env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 30
    while "operator station: " not in log_path.read_text():
        assert time.monotonic() < deadline and proc.poll() is None, log_path.read_text()
        time.sleep(0.1)
    url = log_path.read_text().split("operator station: ")[1].split()[0]
    return proc, url


STATION_TOPICS = (topics.DRIVE, topics.MISSION, topics.remote(topics.ESTOP), topics.remote(topics.ARM_GOAL),
                  topics.remote(topics.ARM_JOG))


@pytest.mark.integration
def test_the_running_station_refuses_foreign_pages_and_publishes_nothing_for_them(ros, tmp_path):
    from websockets.sync.client import connect

    from excavator_ros.qos import for_topic
    from excavator_ros.runtime import message_class
    from stack import spin
    node, env = ros
    received: list[str] = []
    for topic in STATION_TOPICS:
        node.create_subscription(message_class(topics.KNOWN_TYPES[topic]), topic,
                                 lambda _msg, topic=topic: received.append(topic), for_topic(topic), raw=True)
    port = _free_port()
    proc, url = _start_station(env, tmp_path / "web.log", "--port", str(port))
    try:
        token = url.split("token=")[1]
        assert url == f"http://127.0.0.1:{port}/?token={token}"
        own = {"Host": f"127.0.0.1:{port}", "Origin": f"http://127.0.0.1:{port}"}
        attempts = {
            "foreign origin": (f"/ws?token={token}", {**own, "Origin": "http://evil.example"}),
            "rebinding host": (f"/ws?token={token}", {"Host": f"evil.example:{port}", "Origin": f"http://evil.example:{port}"}),
            "missing token": ("/ws", own),
            "wrong token": ("/ws?token=" + "x" * 43, own),
        }
        for name, (path, headers) in attempts.items():
            status, body = _handshake(port, path, headers)
            assert status == 403 and body.startswith("refused: "), (name, status, body)
        status, body = _handshake(port, "/", {"Host": f"evil.example:{port}"})   # the page itself, under a rebound name
        assert status == 403 and "not an address this station serves" in body
        # Even knowing the token, a foreign page's socket is refused before the upgrade.
        from websockets.exceptions import InvalidStatus
        with pytest.raises(InvalidStatus) as refused:
            connect(f"ws://127.0.0.1:{port}/ws?token={token}", origin="http://evil.example", open_timeout=5)
        assert refused.value.response.status_code == 403
        spin(node, 1.5)
        assert received == [], f"a refused handshake made the station publish on {sorted(set(received))}"
        # The station's own page (its Origin, its token) gets through: the probe would have seen the others.
        # (No machine runs here, so it may not drive, stale; an e-stop and a cancel need no machine.)
        with connect(f"ws://127.0.0.1:{port}/ws?token={token}", origin=f"http://127.0.0.1:{port}",
                     open_timeout=5) as browser:
            browser.send('{"op": "take_control"}')
            browser.send('{"op": "cancel"}')
            browser.send('{"op": "estop"}')
            spin(node, 3.0, until=lambda: {topics.MISSION, topics.remote(topics.ESTOP)} <= set(received))
        assert {topics.MISSION, topics.remote(topics.ESTOP)} <= set(received)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    log = (tmp_path / "web.log").read_text()
    assert "refused browser request (forbidden)" in log


@pytest.mark.integration
def test_the_station_serves_https_and_wss_with_a_certificate(ros, tmp_path):
    import trustme
    from websockets.sync.client import connect
    _, env = ros
    authority = trustme.CA()
    cert = authority.issue_cert("127.0.0.1", "localhost")
    certfile, keyfile = tmp_path / "cert.pem", tmp_path / "key.pem"
    cert.cert_chain_pems[0].write_to_path(str(certfile))
    cert.private_key_pem.write_to_path(str(keyfile))
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN)
    token_file.chmod(0o600)
    port = _free_port()
    proc, url = _start_station(env, tmp_path / "web.log", "--port", str(port), "--certfile", str(certfile),
                               "--keyfile", str(keyfile), "--token-file", str(token_file))
    try:
        assert url == f"https://127.0.0.1:{port}/?token={TOKEN}"
        client = ssl.create_default_context()
        authority.configure_trust(client)
        with connect(f"wss://127.0.0.1:{port}/ws?token={TOKEN}", origin=f"https://127.0.0.1:{port}", ssl=client,
                     open_timeout=5) as browser:
            assert '"settings"' in str(browser.recv(timeout=5)) and '"control"' in str(browser.recv(timeout=5))
        status, _ = _handshake(port, f"/ws?token={TOKEN}", {"Host": f"127.0.0.1:{port}",
                                                            "Origin": f"http://127.0.0.1:{port}"}, tls=True)
        assert status == 403           # the plain-http origin of a TLS station is not its own
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_bad_station_options_are_refused_naming_them(tmp_path):
    env = dict(os.environ)
    exe = str(REPO / ".venv" / "bin" / "excavator-console")
    cases = {("--certfile", str(tmp_path / "c.pem")): "both --certfile and --keyfile",
             ("--certfile", str(tmp_path / "c.pem"), "--keyfile", str(tmp_path / "k.pem")): "cannot load them",
             ("--token-file", str(tmp_path / "none")): "cannot read it",
             ("--allow-origin", "example.org"): "is not an origin",
             ("--port", "70000"): "--port must be in 1..65535"}
    for args, text in cases.items():
        result = subprocess.run([exe, "web", *args], env=env, capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and text in result.stderr, (args, result.stderr)
