"""The websocket refuses foreign origins: any web page open in the reviewer's browser could otherwise connect
to the app on 127.0.0.1 (browsers let a page open a websocket to any host) and read and drive the project.

A browser always sends `Origin` on a websocket handshake; the app's own pages send its own origin. websockets
checks it natively (`serve(..., origins=[...])`, HTTP 403 before any message), but viser 1.x builds the
`serve(...)` call itself, inside `viser.infra.WebsockServer._background_worker`, with no way to pass options.
`viser_server` therefore wraps `websockets.asyncio.server.serve` while the ViserServer starts (the call
happens then: the constructor waits until the port is bound), and only for viser's connection handler; if
viser stops calling it that way the server is stopped and refused, never run unprotected.

A handshake without `Origin` is accepted: it cannot come from a web page (only from a local program, which
can read the project folder anyway).
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any
from urllib.parse import urlsplit

import viser
import websockets.asyncio.server

_VISER_HANDLER = "WebsockServer._background_worker.<locals>.ws_handler"
"""The qualified name of viser's connection handler (viser 1.1: `infra/_infra.py`)."""
_LOOPBACK = ("127.0.0.1", "localhost", "[::1]")
_WILDCARD = ("0.0.0.0", "::", "")
_starting = threading.Lock()
"""One ViserServer starts at a time while `serve` is wrapped."""


class OriginCheckUnavailable(RuntimeError):
    """This viser no longer starts its websocket server the way the origin check hooks (a bug to fix here)."""


def own_origins(host: str, port: int, allowed: Sequence[str] = ()) -> list[str]:
    """Origins a page of this server has when the browser reached it by `host`, a loopback name or (bound to
    every interface) this machine's name; plus `allowed` (a reverse proxy's public origin), as browsers
    send it (`normal_origin`)."""
    names = set(_LOOPBACK)
    if host in _WILDCARD:
        names |= {socket.gethostname().lower(), socket.getfqdn().lower(), *_addresses(socket.gethostname())}
    else:
        names.add(f"[{host}]" if ":" in host else host.lower())
    return sorted(f"http://{name}:{port}" for name in names) + [normal_origin(a) for a in allowed]


def normal_origin(origin: str) -> str:
    """An origin as a browser sends it in `Origin`: scheme and host in lower case, the port kept unless it is
    the scheme's default (`HTTPS://Review.Example.org:443/` → `https://review.example.org`)."""
    origin = origin.strip().rstrip("/")
    try:
        parts = urlsplit(origin)
        port = parts.port
    except ValueError:
        return origin
    if not parts.scheme or not parts.hostname:
        return origin
    scheme, host = parts.scheme.lower(), parts.hostname  # urlsplit lower-cases the host
    host = f"[{host}]" if ":" in host else host
    default = {"http": 80, "https": 443}.get(scheme)
    return f"{scheme}://{host}" + ("" if port in (None, default) else f":{port}")


def _addresses(name: str) -> set[str]:
    """The IP addresses `name` resolves to, as they appear in an origin (IPv6 in brackets)."""
    try:
        found = {str(info[4][0]) for info in socket.getaddrinfo(name, None)}
    except OSError:
        return set()
    return {f"[{a}]" if ":" in a else a for a in found}


def _check_version() -> None:
    if not viser.__version__.startswith("1."):
        raise OriginCheckUnavailable(f"viser {viser.__version__}: the websocket origin check is written for "
                                     "viser 1.x; check app/origins.py against this version")


@contextmanager
def _serve_with_origins(host: str, allowed: Sequence[str], applied: list[int]) -> Iterator[None]:
    """Within the block, viser's call of `websockets.asyncio.server.serve` gets `origins=` for the port it
    tries (viser moves to the next port when one is taken); `applied` collects those ports."""
    original: Callable[..., Any] = websockets.asyncio.server.serve

    def serve(handler: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        if getattr(handler, "__qualname__", "") == _VISER_HANDLER and "origins" not in kwargs:
            port = kwargs.get("port", args[1] if len(args) > 1 else None)
            if isinstance(port, int):
                kwargs["origins"] = [*own_origins(host, port, allowed), None]
                applied.append(port)
        return original(handler, *args, **kwargs)

    setattr(websockets.asyncio.server, "serve", serve)  # the module attribute viser calls
    try:
        yield
    finally:
        setattr(websockets.asyncio.server, "serve", original)


def start_checked(start: Callable[[], viser.ViserServer], host: str, allowed: Sequence[str] = ()
                  ) -> viser.ViserServer:
    """`start()` (a ViserServer constructor on `host`) with the websocket refusing every origin but the
    server's own and `allowed`; OriginCheckUnavailable when the hook did not take."""
    _check_version()
    applied: list[int] = []
    with _starting, _serve_with_origins(host, allowed, applied):
        server = start()
    if server.get_port() not in applied:
        server.stop()
        raise OriginCheckUnavailable(f"viser {viser.__version__} started its websocket server without the "
                                     "origin check; refusing to serve (see app/origins.py)")
    return server
