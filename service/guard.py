"""Host and Origin checks (DNS rebinding, cross-origin writes) and CORS as configured.

A page the developer visits must not reach the open loopback server: through DNS
rebinding its requests carry the attacker's name in ``Host`` (400 here), and a
cross-origin form or fetch carries ``Origin`` / ``Sec-Fetch-Site`` (403 for writes that
bring no bearer token; a browser cannot add one cross-origin without a CORS grant).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any
from urllib.parse import urlsplit

from microbake.service.problems import problem_response

__all__ = ["HostOriginGuard", "default_hosts", "host_check"]

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
WILDCARD_ADDRESSES = frozenset({"0.0.0.0", "::", ""})


def default_hosts(host: str, port: int) -> tuple[str, ...]:
    """The bound host, localhost, 127.0.0.1 and [::1], with the port (and without it on 80)."""
    bound = f"[{host}]" if ":" in host else host
    names = [bound.lower(), "localhost", "127.0.0.1", "[::1]"]
    out = [f"{n}:{port}" for n in dict.fromkeys(names)]
    if port == 80:
        out += list(dict.fromkeys(names))
    return tuple(out)


def host_check(configured: Iterable[str], bind: tuple[str, int] | None) -> frozenset[str] | None:
    """The Host values to accept, or None for any: ``configured`` (``*`` = any) when given,
    else the bound address's defaults; a wildcard bind (0.0.0.0, ::) has no default list,
    since any of the machine's names reaches it (and it needs tokens)."""
    names = frozenset(configured)
    if names:
        return None if "*" in names else names
    if bind is None or bind[0] in WILDCARD_ADDRESSES:
        return None
    return frozenset(default_hosts(*bind))


class HostOriginGuard:
    """Pure ASGI middleware (no buffering of bodies): checks every HTTP request."""

    def __init__(self, app: Any, allowed_hosts: frozenset[str] | None, cors_origins: frozenset[str]) -> None:
        self.app, self.allowed_hosts, self.cors_origins = app, allowed_hosts, cors_origins

    def _host_ok(self, host: str) -> bool:
        if self.allowed_hosts is None:
            return True
        if host in self.allowed_hosts:
            return True
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        return name in self.allowed_hosts  # a configured name without a port: any port

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        host = headers.get("host", "").strip().lower()
        if not self._host_ok(host):
            detail = (
                f"this server does not answer to Host {host!r} (served names: "
                f"{', '.join(sorted(self.allowed_hosts or ()))}); set MICROBAKE_ALLOWED_HOSTS to add a name"
            )
            await problem_response(400, detail, title="Unknown host", instance=scope.get("path"))(scope, receive, send)
            return
        if scope["method"] not in SAFE_METHODS and not _has_bearer(headers):
            origin = headers.get("origin", "").strip().lower().rstrip("/")
            site = headers.get("sec-fetch-site", "").strip().lower()
            cross = False
            if origin and origin not in self.cors_origins:
                cross = origin == "null" or urlsplit(origin).netloc != host
            elif not origin and site in ("cross-site", "same-site"):
                cross = True
            if cross:
                detail = (
                    f"a cross-origin {scope['method']} without a token is refused (Origin {origin or '-'}, "
                    f"Sec-Fetch-Site {site or '-'}); send Authorization: Bearer <token>, or list the origin in "
                    "MICROBAKE_CORS_ORIGINS"
                )
                await problem_response(403, detail, title="Cross-origin write refused", instance=scope.get("path"))(
                    scope, receive, send
                )
                return
        await self.app(scope, receive, send)


def _has_bearer(headers: dict[str, str]) -> bool:
    kind, _, token = headers.get("authorization", "").partition(" ")
    return kind.lower() == "bearer" and bool(token.strip())
