"""What the API process and the workers agree on besides the wire models: the Celery task's
name, the baker version in every cache key, the media type of a file name, what a SHA-256
name looks like. Plain values: importing this loads neither a baker nor the native code.
"""

from __future__ import annotations

import re
from pathlib import PurePosixPath

from microbake import __version__

__all__ = ["BAKER_VERSION", "MEDIA_TYPES", "SHA256_PATTERN", "TASK_NAME", "is_sha256", "media_type_for"]

# The one task on the broker: the API sends it by name, a worker runs it (worker/celery_app.py).
TASK_NAME = "microbake.run_job"

# Part of every cache key: a new baker or codec version never reuses old results.
BAKER_VERSION = f"microbake-{__version__}-omm2-dispc1"  # omm2: exact ties, no empty .bary

SHA256_PATTERN = r"^[0-9a-f]{64}$"  # a blob's name: 64 lowercase hex digits
_SHA256 = re.compile(SHA256_PATTERN)

MEDIA_TYPES = {
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
    ".bin": "application/octet-stream",
    ".obj": "model/obj",
    ".bary": "model/vnd.bary",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".tga": "image/x-tga",
    ".tif": "image/tiff",
    ".tiff": "image/tiff",
    ".exr": "image/x-exr",
    ".dds": "image/vnd-ms.dds",
    ".zip": "application/zip",
    ".json": "application/json",
}


def media_type_for(filename: str) -> str:
    """The media type of a file by its suffix (``application/octet-stream`` when unknown)."""
    return MEDIA_TYPES.get(PurePosixPath(filename).suffix.lower(), "application/octet-stream")


def is_sha256(value: str) -> bool:
    """``value`` is a SHA-256 hex digest as blobs are named: 64 lowercase hex digits."""
    return _SHA256.fullmatch(value) is not None
