"""Bearer tokens with read or write scope, from the configuration."""

from __future__ import annotations

import hmac

from fastapi import Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from microbake.service.deps import ServicesDep
from microbake.service.problems import ApiError

__all__ = ["bearer", "require"]

# The OpenAPI security scheme ("bearer"); auto_error=False: the check below answers the
# problems itself. A route's requirement lists its scope as the role ("read" or "write").
bearer = HTTPBearer(
    scheme_name="bearer",
    description="`Authorization: Bearer <token>`; tokens are configured with MICROBAKE_TOKENS, each with read "
    "or write scope (write includes read). The role listed by a route's requirement is the scope it needs.",
    auto_error=False,
)


def require(scope: str):  # type: ignore[no-untyped-def]
    """A dependency: the request must carry a token with ``scope`` (write includes read)."""

    def check(
        services: ServicesDep,
        credentials: HTTPAuthorizationCredentials | None = Security(bearer, scopes=[scope]),  # noqa: B008
    ) -> None:
        if services.open_access:
            return
        challenge = {"WWW-Authenticate": 'Bearer realm="microbake"'}
        if credentials is None:
            raise ApiError(
                401,
                "send Authorization: Bearer <token> (tokens are configured with MICROBAKE_TOKENS)",
                headers=challenge,
            )
        sent = credentials.credentials.encode("latin-1")  # the header's bytes (any, not only ASCII)
        for t in services.settings.tokens:
            if hmac.compare_digest(t.token.encode(), sent):
                if scope == "write" and t.scope != "write":
                    raise ApiError(403, "this token has read scope; the request needs a write token")
                return
        raise ApiError(401, "unknown token", headers=challenge)

    return check
