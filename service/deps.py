"""Typed dependencies of the routes: what ``create_app`` built, one object per app.

Routes ask for what they use (``db: DbDep``, ``store: StoreDep``...) instead of reading
``request.app.state``; a test or another app overrides one with FastAPI's
``app.dependency_overrides``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import Depends, FastAPI, Request

from microbake.service.config import Settings
from microbake.service.db import Database
from microbake.service.metrics import ServiceMetrics
from microbake.service.store import BlobStore

__all__ = [
    "DbDep",
    "Services",
    "ServicesDep",
    "SettingsDep",
    "StoreDep",
    "get_db",
    "get_services",
    "get_settings",
    "get_store",
    "services_of",
]


@dataclasses.dataclass
class Services:
    """Everything the routes reach: configuration, metadata, blobs, the broker."""

    settings: Settings
    db: Database
    store: BlobStore
    metrics: ServiceMetrics
    enqueue: Callable[[str], None]  # sends the job to the broker (raises when it cannot)
    broker_ping: Callable[[], None]
    queue_depth: Callable[[], int]
    open_access: bool = False  # no tokens: every request is allowed (loopback only)
    worker_status: Callable[[], dict[str, Any]] | None = None  # the embedded worker's supervisor, for /readyz
    uploads_in_progress: int = 0  # changed by the event loop only: a plain counter is exact


def services_of(app: FastAPI) -> Services:
    services = getattr(app.state, "services", None)
    if not isinstance(services, Services):
        raise RuntimeError("the app was not made by microbake.service.app.create_app")
    return services


def get_services(request: Request) -> Services:
    return services_of(request.app)


def get_settings(request: Request) -> Settings:
    return services_of(request.app).settings


def get_db(request: Request) -> Database:
    return services_of(request.app).db


def get_store(request: Request) -> BlobStore:
    return services_of(request.app).store


ServicesDep = Annotated[Services, Depends(get_services)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
DbDep = Annotated[Database, Depends(get_db)]
StoreDep = Annotated[BlobStore, Depends(get_store)]
