"""Who may talk to the studio: an Origin and Host check at the websocket and HTTP handshake.

A studio on 127.0.0.1 is still reachable from every web page the user's browser opens: a page on another site can
open ``ws://127.0.0.1:8080`` (a cross-site WebSocket hijack; browsers do not apply the same-origin policy to
websockets), and a site whose name is made to resolve to 127.0.0.1 (DNS rebinding) can even load the studio's
pages as its own. Both carry a tell-tale header the browser sets and a page cannot forge: ``Origin`` names the page
that opened the socket, ``Host`` the name the browser thinks it talks to. ``OriginPolicy.refusal`` answers such a
request with 403 during the handshake, before viser creates any client state and before the studio opens a session.

Allowed are the studio's own origins (``http://localhost:PORT``, ``http://127.0.0.1:PORT``, ``http://[::1]:PORT``
and the ``--host`` it listens on) and the exact origins given with ``--allow-origin`` (a studio served behind a
proxy under another name). A request without ``Origin`` comes from a program, not from a web page (browsers
always send it on websocket handshakes and cross-site requests), and only needs an allowed ``Host``.

viser builds its ``websockets`` server internally and offers no hook for the handshake; ``guarded_handshake``
wraps the server class for the moment a ``ViserServer`` is built, so that the check runs in front of viser's own
``process_request`` (which serves the page files), and reports whether it was installed so the studio can refuse
to start without it.
"""

from __future__ import annotations

import contextlib
import http
import ipaddress
import socket
import threading
from collections.abc import Callable, Iterator
from urllib.parse import urlsplit

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_origin(text: str) -> tuple[str, str, int | None]:
    """``scheme://host[:port]`` -> (scheme, host lower-cased, port or None); ``ValueError`` for anything else."""
    try:
        parts = urlsplit(text.strip())
        port = parts.port
    except ValueError:
        raise ValueError(f"origin {text!r}: not of the form http(s)://HOST[:PORT]") from None
    if parts.scheme not in ("http", "https") or not parts.hostname or parts.path not in ("", "/") \
            or parts.query or parts.fragment or parts.username or parts.password:
        raise ValueError(f"origin {text!r}: not of the form http(s)://HOST[:PORT] (no path, no user)")
    return parts.scheme, parts.hostname.lower(), port


def _split_host(header: str) -> tuple[str, int | None]:
    """A ``Host`` header -> (host lower-cased, port or None); ``ValueError`` when it is not one."""
    _, host, port = parse_origin(f"http://{header.strip()}")
    return host, port


class OriginPolicy:
    """Which ``Origin`` and ``Host`` headers the studio answers; ``port`` is read when a request comes (viser may
    have moved to the next free port)."""

    def __init__(self, listen_host: str, allow_origins: list[str] | tuple[str, ...] = (),
                 port: Callable[[], int] | int = 8080, remote: bool = False):
        self._port = port if callable(port) else (lambda: port)
        self.allow_origins = {self._normal(o) for o in allow_origins}
        names = set(LOOPBACK_NAMES)
        if listen_host not in WILDCARD_HOSTS:
            names.add(listen_host.strip("[]").lower())
        elif remote:  # listening everywhere on purpose: the names this machine is reached by
            names |= _machine_names()
        names |= {parse_origin(o)[1] for o in allow_origins}
        self.hosts = frozenset(names)

    @staticmethod
    def _normal(origin: str) -> str:
        scheme, host, port = parse_origin(origin)
        default = {"http": 80, "https": 443}[scheme]
        return f"{scheme}://{host}:{port or default}"

    def host_allowed(self, header: str | None) -> bool:
        if not header:
            return False
        try:
            host, _ = _split_host(header)
        except ValueError:
            return False
        return host in self.hosts

    def origin_allowed(self, header: str | None) -> bool:
        if header is None:
            return True  # not sent by a web page (see the module docstring)
        try:
            normal = self._normal(header)
            scheme, host, port = parse_origin(header)
        except ValueError:
            return False  # includes "null" (sandboxed frames, file:// pages)
        if normal in self.allow_origins:
            return True
        return scheme == "http" and host in self.hosts and port == self._port()

    def refusal(self, headers) -> str | None:
        """Why a request with these headers is refused, or None when it may go on."""
        host, origin = headers.get("Host"), headers.get("Origin")
        if not self.host_allowed(host):
            return f"host {host!r} is not this studio's (allowed: {', '.join(sorted(self.hosts))})"
        if not self.origin_allowed(origin):
            return (f"origin {origin!r} is not this studio's; start the studio with --allow-origin {origin} "
                    "if it serves that page")
        return None

    def process_request(self, connection, request):
        """The ``websockets`` hook: a 403 for a refused request, None to go on with the handshake."""
        why = self.refusal(request.headers)
        if why is None:
            return None
        connection.logger.info("refused %s: %s", request.path, why)
        return connection.respond(http.HTTPStatus.FORBIDDEN, f"modbot studio: {why}\n")


def _machine_names() -> set[str]:
    names = {socket.gethostname().lower(), socket.getfqdn().lower()}
    try:
        for info in socket.getaddrinfo(socket.gethostname(), None):
            names.add(str(info[4][0]).lower())
    except OSError:
        pass
    return names


_PATCH_LOCK = threading.Lock()


@contextlib.contextmanager
def guarded_handshake(policy: OriginPolicy) -> Iterator[dict]:
    """While the block runs, every ``websockets`` server built puts ``policy`` in front of its own
    ``process_request``. Yields a dict whose ``installed`` is True once a server took the check."""
    import websockets.asyncio.server as ws_server

    original = ws_server.serve
    report = {"installed": False}

    class GuardedServe(original):  # type: ignore[misc, valid-type]
        def __init__(self, *args, process_request=None, **kwargs):
            inner = process_request

            def checked(connection, request):
                refused = policy.process_request(connection, request)
                if refused is not None:
                    return refused
                return inner(connection, request) if inner is not None else None

            super().__init__(*args, process_request=checked, **kwargs)
            report["installed"] = True

    with _PATCH_LOCK:
        ws_server.serve = GuardedServe
        try:
            yield report
        finally:
            ws_server.serve = original
