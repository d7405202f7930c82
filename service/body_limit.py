"""A size limit on the JSON body of ``POST /v1/jobs``, before FastAPI parses it.

FastAPI reads a JSON body whole and parses it: a 300 MB body took the API to 959 MB. This
ASGI middleware answers 413 (a problem naming ``max_job_body_bytes``) when Content-Length
says more than the limit, and otherwise reads the body itself, counting, up to the limit
(a chunked body has no Content-Length), then hands the bytes it read to the app.
"""

from __future__ import annotations

from typing import Any

from microbake.service.problems import problem_response

__all__ = ["JobBodyLimit"]

Scope = dict[str, Any]


class JobBodyLimit:
    def __init__(self, app: Any, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["method"] != "POST" or scope["path"].rstrip("/") != "/v1/jobs":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            await self._refuse(scope, receive, send)
            return
        body = bytearray()
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            if len(body) > self.max_bytes:
                await self._refuse(scope, receive, send)
                return
            if not message.get("more_body", False):
                break
        sent = False

        async def replay() -> dict[str, Any]:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": bytes(body), "more_body": False}
            later: dict[str, Any] = await receive()
            return later

        await self.app(scope, replay, send)

    async def _refuse(self, scope: Scope, receive: Any, send: Any) -> None:
        detail = (
            f"the job request body is larger than the limit of {self.max_bytes} bytes; the setting"
            " max_job_body_bytes (MICROBAKE_MAX_JOB_BODY_BYTES) raises it"
        )
        response = problem_response(413, detail, instance=scope["path"], headers={"Connection": "close"})
        await response(scope, receive, send)
