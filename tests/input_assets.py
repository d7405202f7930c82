"""Small hand-made inputs for the input-hardening tests: a textured MASK quad as .gltf."""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

# Every form of a uri that names something outside the asset's folder (or not a file).
# ``secret.bin`` is written beside the folder; ``link.bin`` is a symlink inside it to that.
TRAVERSALS = [
    "/etc/passwd",
    "../secret.bin",
    "%2e%2e/secret.bin",
    "sub/%2E%2E/%2e%2e/secret.bin",
    "file:///etc/passwd",
    "http://example.com/quad.bin",
    "link.bin",
    "/dev/zero",
    "/proc/self/environ",
    "fifo.bin",
]
SECRET = b"SECRET-BYTES-OUTSIDE-THE-UPLOAD"


def quad_gltf(folder: Path, *, buffer_uri: str = "quad.bin", image_uri: str = "alpha.png", **extra: Any) -> Path:
    """``folder/quad.gltf``: two triangles over a 4x4 RGBA texture whose left half is
    transparent, alphaMode MASK; ``extra`` entries are merged into the JSON. Also writes
    ``secret.bin`` beside the folder, and ``link.bin`` (a symlink to it) and ``fifo.bin``
    (a FIFO) inside it, for the traversal cases."""
    from microbake import images

    folder.mkdir(parents=True, exist_ok=True)
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    (folder / "quad.bin").write_bytes(blob)
    rgba = np.full((4, 4, 4), 255, np.uint8)
    rgba[:, :2, 3] = 0
    images.save_png(folder / "alpha.png", rgba)
    (folder.parent / "secret.bin").write_bytes(SECRET)
    if not (folder / "link.bin").is_symlink():
        os.symlink(folder.parent / "secret.bin", folder / "link.bin")
    if not (folder / "fifo.bin").exists():
        os.mkfifo(folder / "fifo.bin")
    doc: dict[str, Any] = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": buffer_uri, "byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 32},
            {"buffer": 0, "byteOffset": 80, "byteLength": 12},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
        "images": [{"uri": image_uri}],
        "samplers": [{"magFilter": 9728}],
        "textures": [{"source": 0, "sampler": 0}],
        "materials": [
            {"name": "leaf", "alphaMode": "MASK", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}
        ],
        "meshes": [
            {
                "name": "quad",
                "primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}],
            }
        ],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }
    for k, v in extra.items():
        doc[k] = v
    out = folder / "quad.gltf"
    out.write_text(json.dumps(doc))
    return out


def png_header(width: int, height: int, pad: int = 4 << 20) -> bytes:
    """A PNG that declares ``width`` x ``height`` RGBA (a valid IHDR with its CRC), then an
    ancillary chunk of ``pad`` bytes (a real bomb is megabytes; OpenImageIO's own check of
    the header against the file size lets those through), one tiny IDAT and IEND: a
    decompression bomb's header without the cost of compressing its pixels."""
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    padding = chunk(b"paDd", bytes(pad))
    idat = chunk(b"IDAT", zlib.compress(b"\0" * 64))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + padding + idat + chunk(b"IEND", b"")


def zip_bomb(path: Path, member_bytes: int = 1 << 30, members: int = 1) -> Path:
    """A zip whose ``members`` members are ``member_bytes`` zeros each, deflated: written
    in 1 MiB chunks, so neither the test nor the file (about 1 MB per GiB) is large."""
    import zipfile

    chunk = bytes(1 << 20)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        z.writestr("scene/quad.gltf", '{"asset": {"version": "2.0"}}')
        for k in range(members):
            with z.open(f"scene/zeros{k}.bin", "w", force_zip64=True) as f:
                left = member_bytes
                while left > 0:
                    f.write(chunk[: min(left, len(chunk))])
                    left -= len(chunk)
    return path
