"""The studio answers only its own pages: a websocket or HTTP request with a foreign Origin or Host is refused at
the handshake, before viser or the studio keep anything of it (a real websocket client, real sockets)."""

import socket
import time

import pytest
import viser
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from app.origin import OriginPolicy
from app.serve import main
from app.server import Studio, StudioConfig

PROTOCOL = [f"viser-v{viser.__version__}"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def studio(tmp_path):
    st = Studio(StudioConfig(port=_free_port(), checkpoint="tripod", runs_dir=str(tmp_path / "runs"),
                             allow_origins=("https://studio.example.org",)))
    yield st
    st.stop()


def _http(port: int, host: str, origin: str | None = None, upgrade: bool = False) -> int:
    """The status code of a raw request naming ``host`` (as a DNS-rebound page's browser would)."""
    lines = ["GET / HTTP/1.1", f"Host: {host}"]
    if origin:
        lines.append(f"Origin: {origin}")
    if upgrade:
        lines += ["Upgrade: websocket", "Connection: Upgrade", "Sec-WebSocket-Version: 13",
                  "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==", f"Sec-WebSocket-Protocol: {PROTOCOL[0]}"]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        status = s.recv(4096).split(b"\r\n", 1)[0]
    return int(status.split()[1])


def _nothing_kept(studio) -> bool:
    time.sleep(0.3)  # a connect callback, had one run, would have registered by now
    return not studio.server.get_clients() and not studio.sessions


def test_a_foreign_origin_gets_no_websocket_and_no_session(studio):
    url = f"ws://127.0.0.1:{studio.port}"
    for origin in ("http://evil.example", f"http://evil.example:{studio.port}", "null",
                   f"http://127.0.0.1:{studio.port + 1}", f"https://localhost:{studio.port}"):
        with pytest.raises(InvalidStatus) as refused:
            connect(url, origin=origin, subprotocols=PROTOCOL, open_timeout=10)
        assert refused.value.response.status_code == 403, origin
        assert b"not this studio's" in refused.value.response.body
    assert _nothing_kept(studio)


def test_a_foreign_host_is_refused_for_pages_and_websockets(studio):
    port = studio.port
    assert _http(port, f"evil.example:{port}") == 403  # DNS rebinding: the page would load as evil.example's
    assert _http(port, f"evil.example:{port}", upgrade=True) == 403
    assert _http(port, f"127.0.0.1:{port}", origin="http://evil.example") == 403
    assert _nothing_kept(studio)
    assert _http(port, f"localhost:{port}") == 200  # the studio's own page still loads
    assert _http(port, f"127.0.0.1:{port}", origin=f"http://127.0.0.1:{port}") == 200


def test_its_own_origin_and_allowed_origins_connect(studio):
    for origin in (f"http://127.0.0.1:{studio.port}", f"http://localhost:{studio.port}",
                   "https://studio.example.org"):
        with connect(f"ws://127.0.0.1:{studio.port}", origin=origin, subprotocols=PROTOCOL, open_timeout=10) as ws:
            assert ws.subprotocol == PROTOCOL[0]


def test_listening_beyond_loopback_needs_an_explicit_flag(capsys):
    assert main(["--host", "0.0.0.0", "--port", str(_free_port())]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-remote" in err[0]
    assert main(["--allow-origin", "studio.example.org/x", "--port", str(_free_port())]) == 2
    assert "not of the form http(s)://HOST[:PORT]" in capsys.readouterr().err


def test_the_policy_on_its_own():
    policy = OriginPolicy("127.0.0.1", ["https://proxy.example:8443"], port=8080)
    assert policy.refusal({"Host": "127.0.0.1:8080", "Origin": "http://localhost:8080"}) is None
    assert policy.refusal({"Host": "localhost:8080"}) is None  # a program, not a page
    assert policy.refusal({"Host": "proxy.example:8443", "Origin": "https://proxy.example:8443"}) is None
    assert policy.refusal({"Host": "127.0.0.1:8080", "Origin": "https://proxy.example"}) is not None  # port 443
    assert policy.refusal({"Origin": "http://localhost:8080"}) is not None  # no Host header
    assert policy.refusal({"Host": "127.0.0.1.evil.example:8080"}) is not None
    assert policy.refusal({"Host": "[::1]:8080", "Origin": "http://[::1]:8080"}) is None
