"""A validator-style check of EXT_mesh_opacity_micromap in a glTF (rules of shared/spec/gltf.md)."""

from __future__ import annotations

import itertools
import struct
from collections import Counter
from typing import Any

import numpy as np

from microbake import gltf, omm

EXT = "EXT_mesh_opacity_micromap"
INDEX_TYPES = {5120, 5121, 5122, 5123, 5124, 5125}


def check_glb_container(data: bytes) -> None:
    magic, version, length = struct.unpack_from("<III", data)
    assert magic == 0x46546C67 and version == 2 and length == len(data)
    jlen, jtype = struct.unpack_from("<II", data, 12)
    assert jtype == 0x4E4F534A and jlen % 4 == 0
    pos = 20 + jlen
    if pos < length:
        blen, btype = struct.unpack_from("<II", data, pos)
        assert btype == 0x004E4942 and blen % 4 == 0 and pos + 8 + blen == length


def check(doc: gltf.Document) -> list[dict[str, Any]]:
    """Asserts every rule; returns, per primitive with the extension, its decoded states."""
    js = doc.json
    assert EXT in js.get("extensionsUsed", []) and EXT not in js.get("extensionsRequired", [])
    views, accs = js["bufferViews"], js["accessors"]
    for i, v in enumerate(views):
        assert v["byteLength"] >= 1, f"bufferView {i} is empty (glTF: byteLength >= 1)"
        assert v.get("byteOffset", 0) + v["byteLength"] <= len(doc.buffers[v["buffer"]]), f"bufferView {i}"
    maps = js["extensions"][EXT]["micromaps"]
    assert maps, "a primitive's micromap is required, so micromaps[] is never empty"
    records = []
    for m in maps:
        dv, tv = views[m["data"]], views[m["triangles"]]
        assert "byteStride" not in dv and "byteStride" not in tv
        assert tv["byteLength"] % 8 == 0
        data, tri = doc.buffer_view(m["data"]), doc.buffer_view(m["triangles"])
        rec = np.frombuffer(tri, omm.DESCRIPTOR_DTYPE)
        assert len(m["usageCounts"]) == len(m["usageLevels"]) == len(m["usageFormats"])
        assert all(c >= 1 for c in m["usageCounts"])
        want: Counter[tuple[int, int]] = Counter()
        for c, lv, f in zip(m["usageCounts"], m["usageLevels"], m["usageFormats"], strict=True):
            want[(lv, f)] += c
        have = Counter((int(r["subdivision_level"]), int(r["format"])) for r in rec)
        assert want == have
        spans = []
        for r in rec:
            lv, f = int(r["subdivision_level"]), int(r["format"])
            assert 0 <= lv <= 12 and f in (1, 2)
            size = omm.block_bytes(f, lv)
            assert int(r["offset"]) + size <= len(data)
            spans.append((int(r["offset"]), int(r["offset"]) + size))
        spans.sort()
        assert all(a[1] <= b[0] for a, b in itertools.pairwise(spans)), "regions overlap"
        records.append((data, rec))
    out = []
    for mi, mesh in enumerate(js["meshes"]):
        for pi, prim in enumerate(mesh["primitives"]):
            ext = prim.get("extensions", {}).get(EXT)
            if ext is None:
                continue
            assert prim.get("mode", 4) == 4
            data, rec = records[ext["micromap"]]
            count = (
                accs[prim["indices"]]["count"] if "indices" in prim else accs[prim["attributes"]["POSITION"]]["count"]
            ) // 3
            base = ext.get("micromapBaseTriangle", 0)
            if "micromapIndices" in ext:
                a = accs[ext["micromapIndices"]]
                assert a["type"] == "SCALAR" and a["componentType"] in INDEX_TYPES and not a.get("normalized")
                assert a["count"] == count and "byteStride" not in views[a["bufferView"]]
                lookup = doc.accessor(ext["micromapIndices"]).astype(np.int64)
                if a["componentType"] in (5121, 5123, 5125):  # two's complement in unsigned types
                    bits = {5121: 8, 5123: 16, 5125: 32}[a["componentType"]]
                    lookup = np.where(lookup >= 1 << (bits - 1), lookup - (1 << bits), lookup)
            else:
                lookup = np.arange(count)
            states = []
            for m in lookup.tolist():
                assert m >= -4
                if m < 0:
                    states.append(("special", -m - 1))
                    continue
                assert m + base < len(rec)
                r = rec[m + base]
                states.append(
                    ("block", omm.decode_block(data, int(r["offset"]), int(r["subdivision_level"]), int(r["format"])))
                )
            out.append({"mesh": mi, "primitive": pi, "states": states})
    return out
