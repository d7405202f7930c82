"""RFC 9457 problem details for every error the API returns."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

__all__ = ["ApiError", "content_disposition", "document_problems", "install_handlers", "problem_response"]

log = logging.getLogger("microbake.service")
MEDIA = "application/problem+json"
TITLES = {
    400: "Bad request",
    401: "Unauthorized",
    403: "Forbidden",
    404: "Not found",
    405: "Method not allowed",
    408: "Request timeout",
    409: "Conflict",
    413: "Payload too large",
    415: "Unsupported media type",
    416: "Range not satisfiable",
    422: "Unprocessable content",
    500: "Internal server error",
    503: "Service unavailable",
    507: "Insufficient storage",
}


class ApiError(Exception):
    def __init__(
        self,
        status: int,
        detail: str,
        *,
        title: str | None = None,
        type_: str = "about:blank",
        headers: dict[str, str] | None = None,
        **extra: Any,
    ) -> None:
        super().__init__(detail)
        self.status, self.detail, self.title, self.type, self.headers, self.extra = (
            status,
            detail,
            title or TITLES.get(status, "Error"),
            type_,
            headers,
            extra,
        )


def problem_response(
    status: int,
    detail: str,
    *,
    title: str | None = None,
    instance: str | None = None,
    type_: str = "about:blank",
    headers: dict[str, str] | None = None,
    **extra: Any,
) -> JSONResponse:
    body = {"type": type_, "title": title or TITLES.get(status, "Error"), "status": status, "detail": detail}
    if instance:
        body["instance"] = instance
    body.update(extra)
    return JSONResponse(body, status_code=status, media_type=MEDIA, headers=headers)


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api(request: Request, e: ApiError) -> JSONResponse:
        return problem_response(
            e.status, e.detail, title=e.title, instance=request.url.path, type_=e.type, headers=e.headers, **e.extra
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, e: RequestValidationError) -> JSONResponse:
        errors = [
            {"loc": list(err.get("loc", ())), "msg": err.get("msg", ""), "type": err.get("type", "")}
            for err in e.errors()
        ]
        first = errors[0] if errors else {"loc": [], "msg": "invalid request"}
        where = ".".join(str(x) for x in first["loc"] if x != "body") or "request"
        detail = f"{where}: {first['msg']}" + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else "")
        return problem_response(422, detail, title="Invalid request", instance=request.url.path, errors=errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, e: StarletteHTTPException) -> JSONResponse:
        detail = e.detail if isinstance(e.detail, str) else str(e.detail)
        if e.status_code == 404 and detail == "Not Found":
            detail = f"no route for {request.method} {request.url.path}"
        if e.status_code == 405:
            detail = f"{request.method} is not allowed on {request.url.path}"
        return problem_response(e.status_code, detail, instance=request.url.path, headers=getattr(e, "headers", None))

    @app.exception_handler(Exception)
    async def _internal(request: Request, e: Exception) -> JSONResponse:
        log.error("%s %s failed", request.method, request.url.path, exc_info=e)
        return problem_response(500, f"unexpected {type(e).__name__}; see the server log", instance=request.url.path)


def content_disposition(filename: str) -> str:
    """An attachment header for any file name: an ASCII fallback and the RFC 5987 UTF-8 form."""
    from urllib.parse import quote

    ascii_name = "".join(c if 32 <= ord(c) < 127 and c not in '"\\' else "_" for c in filename) or "download"
    return f"attachment; filename=\"{ascii_name}\"; filename*=UTF-8''{quote(filename, safe='')}"


# -- the problem bodies in the OpenAPI document ------------------------------------------

_REF = "#/components/schemas/"
_FIELD_ERROR = {
    "type": "object",
    "description": "One field that failed validation.",
    "required": ["loc", "msg"],
    "properties": {
        "loc": {
            "type": "array",
            "items": {"type": ["string", "integer"]},
            "description": 'Where: ["body", "kind"], ["query", "limit"], ["params", "level"]...',
        },
        "msg": {"type": "string"},
        "type": {"type": "string", "description": "pydantic's error type (int_type, missing...)"},
    },
}
_VALIDATION_PROBLEM = {
    "description": "A 422 problem: the request's body, path, query or job params are invalid. `detail` names "
    "the first field and what is wrong with it; `errors` (when fields failed validation) lists every one.",
    "allOf": [
        {"$ref": _REF + "Problem"},
        {
            "type": "object",
            "properties": {
                "status": {"const": 422},
                "errors": {"type": "array", "items": {"$ref": _REF + "FieldError"}},
            },
        },
    ],
}
_GENERIC = {
    "4XX": "Another client error (400 for a Host this server does not answer to, 413 for a body over a limit...)",
    "5XX": "A server error (500; 503 with Retry-After when a dependency is down; 507 when the disk is full)",
}
_AUTH = {
    "401": "No bearer token, or an unknown one (`WWW-Authenticate: Bearer`)",
    "403": "The token has read scope and the route needs write, or a cross-origin write came without a token",
}


def document_problems(doc: dict[str, Any], *, open_access: bool = False) -> dict[str, Any]:
    """Edits a generated OpenAPI document so that it says what the handlers above send:
    every 4xx/5xx answer is ``application/problem+json`` (``Problem``; 422 ``ValidationProblem``,
    not FastAPI's ``HTTPValidationError``), the routes behind a token list 401 and 403, and
    the open routes say ``security: []`` (on a server that runs open, ``{}`` joins every
    requirement: the token is optional there). Returns ``doc``."""
    from microbake.api.models import Problem

    schemas = doc.setdefault("components", {}).setdefault("schemas", {})
    for name in ("HTTPValidationError", "ValidationError"):
        schemas.pop(name, None)
    if "Problem" not in schemas:
        schemas["Problem"] = Problem.model_json_schema(ref_template=_REF + "{model}")
    schemas["Problem"]["description"] = (
        "RFC 9457 problem details, the body of every error (`application/problem+json`): `detail` says what to "
        "change; some problems add members (`errors`, `checks`...)."
    )
    schemas["FieldError"], schemas["ValidationProblem"] = _FIELD_ERROR, _VALIDATION_PROBLEM
    open_paths = []
    for path, item in doc.get("paths", {}).items():
        for method, op in item.items():
            responses = op.setdefault("responses", {})
            secured = bool(op.get("security"))
            extra = {**(_AUTH if secured else {}), **_GENERIC}
            for code, description in extra.items():
                responses.setdefault(code, {"description": description})
            for code, response in responses.items():
                if code[0] in "45":
                    schema = "ValidationProblem" if code == "422" else "Problem"
                    response["content"] = {MEDIA: {"schema": {"$ref": _REF + schema}}}
                    if code == "422" and response.get("description") in (None, "", "Validation Error"):
                        response["description"] = "Invalid request: the path, query, body or job params"
            if not secured:
                op["security"] = []  # open: no token needed
                open_paths.append(f"{method.upper()} {path}")
            elif open_access:
                op["security"].append({})  # this server checks no token: anonymous works too
    schemes = doc["components"].get("securitySchemes", {})
    for scheme in schemes.values():
        if open_access:
            scheme["description"] = (
                scheme.get("description", "") + " This server runs open (no tokens configured, loopback "
                "only): it checks no token."
            )
    if open_paths:
        doc["info"]["description"] = (
            doc["info"].get("description", "")
            + "\n\nOpen routes (no token): "
            + ", ".join(f"`{p}`" for p in open_paths)
            + ", and this document (`/openapi.json`) with its pages `/docs` and `/redoc`."
        )
    return doc
