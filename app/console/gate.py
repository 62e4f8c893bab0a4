"""Who may reach a viser server: the console's own page only, on the port asked for.

viser 1.1.1 exposes no hook for its HTTP/websocket handshake, accepts any Origin, sends no
framing headers and silently moves to the next port when one is busy. The clean place is the
`process_request` that viser passes to `websockets.asyncio.server.serve`: while a server is being
constructed (viser calls `serve` synchronously inside `ViserServer.__init__`) we hand viser a
`serve` that puts `Gate.check` in front of viser's own handler, and shortens the websocket ping
so a controller whose browser stops answering is disconnected within ~5 s (the heartbeat). The
port is checked by binding it first, and the bound port compared after.
"""

from __future__ import annotations

import contextlib
import dataclasses
import http
import io
import ipaddress
import secrets
import socket
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import viser
import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from perception.errors import ConfigError

HEARTBEAT_S = (1.0, 4.0)  # websocket ping interval, pong timeout: a silent client is gone within 5 s
FRAMING_HEADERS = {"X-Frame-Options": "DENY", "Content-Security-Policy": "frame-ancestors 'none'"}
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
_construction = threading.Lock()  # the swapped `serve` is only in place while one server is built


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def access_token(host: str, allow_remote: bool) -> str | None:
    """No token on loopback (the Origin check keeps other sites out); a non-loopback bind must
    be asked for explicitly and then needs a per-run token in the URL."""
    if is_loopback(host):
        return None
    if not allow_remote:
        raise ConfigError(
            f"--host {host} would let anyone on that network drive the robot; "
            "add --allow-remote if that is what you want"
        )
    return secrets.token_urlsafe(16)


@dataclass(frozen=True)
class Gate:
    """The handshake check: the page and its websocket only under /<token>/ (when there is a
    token), the websocket only from the page's own origin, on a host name the server answers to."""

    port: int
    token: str | None
    loopback: bool

    def prefix(self) -> str:
        return f"/{self.token}" if self.token else ""

    def _host_allowed(self, host: str) -> bool:
        return not self.loopback or host.rsplit(":", 1)[0] in LOOPBACK_NAMES

    def check(self, request: Request) -> Request | Response:
        """A request to pass on to viser (token stripped from the path), or the refusal."""
        host = request.headers.get("Host", "")
        if not self._host_allowed(host):
            return refusal(http.HTTPStatus.FORBIDDEN, f"host {host!r} is not served here")
        path, _, query = request.path.partition("?")
        if self.token:
            if path != self.prefix() and not path.startswith(self.prefix() + "/"):
                return refusal(http.HTTPStatus.FORBIDDEN, "open the console with the URL it printed (token)")
            path = path[len(self.prefix()) :] or "/"
        if request.headers.get("Upgrade", "").lower() == "websocket":
            origin = request.headers.get("Origin")
            if origin != f"http://{host}":
                return refusal(http.HTTPStatus.FORBIDDEN, f"websocket from origin {origin!r} refused")
        return dataclasses.replace(request, path=path + (f"?{query}" if query else ""))

    def wrap(self, inner: Any) -> Any:
        """`process_request` for websockets: the check first, then viser's file server, whose
        pages get headers that forbid framing."""

        def process_request(connection: Any, request: Request) -> Response | None:
            checked = self.check(request)
            if isinstance(checked, Response):
                return checked
            response = inner(connection, checked) if inner is not None else None
            if response is not None:
                response.headers.update(FRAMING_HEADERS)
            return response

        return process_request


def refusal(status: http.HTTPStatus, text: str) -> Response:
    headers = Headers({"Content-Type": "text/plain; charset=utf-8", **FRAMING_HEADERS})
    return Response(status.value, status.phrase, headers, (text + "\n").encode())


def check_port_free(host: str, port: int) -> None:
    """viser would silently take the next free port; the operator asked for this one."""
    if port == 0:
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio's server does
        try:
            probe.bind((host, port))
        except OSError as error:
            raise ConfigError(
                f"port {port} on {host} is in use ({error.strerror}): stop the other "
                "server or pass another --port"
            ) from None


@contextlib.contextmanager
def _gated_serve(gate: Gate) -> Iterator[None]:
    original = websockets.asyncio.server.serve

    def serve(handler: Any, host: Any, port: Any, *, process_request: Any = None, **kwargs: Any) -> Any:
        kwargs.update(ping_interval=HEARTBEAT_S[0], ping_timeout=HEARTBEAT_S[1], close_timeout=1.0)
        return original(handler, host, port, process_request=gate.wrap(process_request), **kwargs)

    websockets.asyncio.server.serve = serve  # type: ignore[assignment,misc]
    try:
        yield
    finally:
        websockets.asyncio.server.serve = original  # type: ignore[misc]


def start_server(host: str, port: int, token: str | None = None) -> viser.ViserServer:
    """A viser server behind the gate, on exactly `port` (0: any free one)."""
    check_port_free(host, port)
    with _construction:
        gate = Gate(port, token, is_loopback(host))
        # viser prints its own banner to stdout whatever `verbose` says, with `localhost` for a
        # wildcard bind and without the token: a URL the gate refuses. The command prints the
        # right one (`page_url`) instead.
        with _gated_serve(gate), contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(host=host, port=port, verbose=False)
    if port and server.get_port() != port:  # taken between the check and the bind
        server.stop()
        raise ConfigError(f"port {port} on {host} is in use: stop the other server or pass another --port")
    return server


def shown_host(host: str) -> str:
    """The address to print for a bind: a wildcard (0.0.0.0, ::) is no address an operator can
    open, so the machine's address on its outgoing interface (or else its name) stands for it."""
    if host not in ("0.0.0.0", "::"):
        return host
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # picks the outgoing interface; no packet is sent
            return probe.getsockname()[0]
        except OSError:
            return socket.gethostname()


def page_url(host: str, port: int, token: str | None) -> str:
    host = shown_host(host)
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/" + (f"{token}/" if token else "")
