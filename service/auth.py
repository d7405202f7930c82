"""Bearer tokens with read or write scope, from the configuration."""

from __future__ import annotations

import hmac

from fastapi import Request

from microbake.service.deps import ServicesDep
from microbake.service.problems import ApiError

__all__ = ["require"]


def require(scope: str):  # type: ignore[no-untyped-def]
    """A dependency: the request must carry a token with ``scope`` (write includes read)."""

    def check(request: Request, services: ServicesDep) -> None:
        if services.open_access:
            return
        header = request.headers.get("authorization", "")
        kind, _, token = header.partition(" ")
        challenge = {"WWW-Authenticate": 'Bearer realm="microbake"'}
        if kind.lower() != "bearer" or not token:
            raise ApiError(
                401,
                "send Authorization: Bearer <token> (tokens are configured with MICROBAKE_TOKENS)",
                headers=challenge,
            )
        for t in services.settings.tokens:
            if hmac.compare_digest(t.token, token):
                if scope == "write" and t.scope != "write":
                    raise ApiError(403, "this token has read scope; the request needs a write token")
                return
        raise ApiError(401, "unknown token", headers=challenge)

    return check
