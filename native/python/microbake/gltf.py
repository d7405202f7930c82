"""glTF 2.0 in and out: .gltf (external or data: URIs) and .glb, accessors, new buffer data.

Enough of the format for micromap tools: read any accessor (byteStride, normalized,
sparse), append binary data to a document, and save it either as .gltf (the new data in a
``<name>.bin`` beside it, the input's external files copied along when the folder changes)
or as one self-contained .glb (every buffer and every image a texture uses packed into the
BIN chunk). Nothing else in the input JSON is dropped. :func:`check` is a structural
self-check of what was written (the pipeline's validation report of a .glb it outputs).

External files are read only from inside the document's folder (see :func:`resolve_uri`):
an input is untrusted, and whatever it names is packed into the output that goes back to
its sender.
"""

from __future__ import annotations

import base64
import copy
import dataclasses
import json
import math
import os
import shutil
import stat
import struct
import urllib.parse
from pathlib import Path, PurePosixPath
from typing import Any, TypeGuard

import numpy as np
import numpy.typing as npt

from microbake.errors import InputError, LimitExceeded
from microbake.files import atomic_write  # re-exported: gltf.atomic_write is public

__all__ = [
    "COMPONENT_DTYPES",
    "MAX_BYTES",
    "OMM_EXTENSION",
    "Document",
    "GltfError",
    "atomic_write",
    "check",
    "load",
    "load_bytes",
    "resolve_uri",
]

COMPONENT_DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5124: "<i4", 5125: "<u4", 5126: "<f4"}
_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942
MAX_BYTES = 1 << 30  # default of load's max_bytes


class GltfError(InputError):
    """A glTF document that cannot be read or written as asked."""


def resolve_uri(base: Path | None, uri: Any, name: str) -> Path:
    """The regular file a relative ``uri`` (percent-decoded) names inside the folder ``base``.

    Refused with :class:`GltfError`, naming the uri: any scheme (``file:``, ``http:``; a
    ``data:`` URI is not a file and never reaches here), an absolute path, a ``..`` part,
    a path that leaves ``base`` once symlinks are followed, and anything that is not a
    regular file (a device such as ``/dev/zero``, a FIFO, a folder). An input is untrusted:
    without this, ``../../proc/self/environ`` is read from the server's disk and shipped
    back inside the output.
    """
    if not isinstance(uri, str) or not uri:
        raise GltfError(f"{name}: a uri must be a non-empty string, not {uri!r}")
    try:
        scheme = urllib.parse.urlsplit(uri).scheme
    except ValueError:
        scheme = "?"
    if scheme:
        raise GltfError(f"{name}: uri {uri!r} is refused: only relative paths inside the asset's folder and data: URIs")
    rel = urllib.parse.unquote(uri)
    parts = PurePosixPath(rel).parts
    if rel.startswith("/") or "\0" in rel or ".." in parts or not parts:
        raise GltfError(f"{name}: uri {uri!r} is refused: it must be a relative path inside the asset's folder")
    if base is None:
        raise GltfError(f"{name}: external file {uri!r} but no folder to find it in")
    root = os.path.realpath(base)
    real = os.path.realpath(os.path.join(root, rel))
    if not real.startswith(root.rstrip(os.sep) + os.sep):
        raise GltfError(f"{name}: uri {uri!r} is refused: it leaves the asset's folder (through a symlink)")
    try:
        mode = os.stat(real).st_mode
    except OSError as e:
        raise GltfError(f"{name}: cannot read {uri!r}: {e.strerror}") from None
    if not stat.S_ISREG(mode):
        raise GltfError(f"{name}: uri {uri!r} is refused: not a regular file")
    return Path(real)


@dataclasses.dataclass
class Document:
    """``json``: the glTF JSON; ``buffers``: the bytes of each buffer (index order);
    ``base``: the folder relative URIs resolve against; ``name``: for messages."""

    json: dict[str, Any]
    buffers: list[bytearray]
    base: Path | None
    name: str
    max_bytes: int = MAX_BYTES  # what reading may produce: the file, its buffers, one accessor's array
    read: int = 0  # bytes read so far (the document itself, buffers, images)

    def _charge(self, n: int, what: str) -> None:
        """Counts ``n`` more bytes read, before they are read."""
        if self.read + n > self.max_bytes:
            raise LimitExceeded(
                f"{self.name}: {what} takes the bytes read past the limit of {self.max_bytes} (max_bytes)",
                "max_bytes",
                self.max_bytes,
            )
        self.read += n

    # ---- reading ---------------------------------------------------------------------
    def _resolve(self, uri: str) -> bytes:
        if uri.startswith("data:"):
            self._charge(len(uri) * 3 // 4, "a data: URI")
            try:
                return base64.b64decode(uri.split(",", 1)[1])
            except (IndexError, ValueError) as e:
                raise GltfError(f"{self.name}: a data: URI is not base64 ({e})") from None
        p = resolve_uri(self.base, uri, self.name)
        try:
            with open(p, "rb") as f:
                st = os.fstat(f.fileno())
                if not stat.S_ISREG(st.st_mode):  # swapped since resolve_uri looked
                    raise GltfError(f"{self.name}: uri {uri!r} is refused: not a regular file")
                self._charge(st.st_size, repr(uri))
                return f.read(st.st_size)
        except OSError as e:
            raise GltfError(f"{self.name}: cannot read {uri!r}: {e.strerror}") from None

    def buffer_view(self, index: int) -> bytes:
        views = self.json.get("bufferViews", [])
        if not 0 <= index < len(views):
            raise GltfError(f"{self.name}: bufferView {index} does not exist")
        v = views[index]
        buf = self.buffers[v["buffer"]]
        start, length = v.get("byteOffset", 0), v["byteLength"]
        if start + length > len(buf):
            raise GltfError(f"{self.name}: bufferView {index} runs past the end of buffer {v['buffer']}")
        return bytes(buf[start : start + length])

    def accessor(self, index: int, type_: str | None = None) -> npt.NDArray[Any]:
        """(count,) for SCALAR, else (count, components); normalized integers become floats.
        ``type_`` (e.g. "VEC2"): the type the caller needs; another is a :class:`GltfError`."""
        accs = self.json.get("accessors", [])
        if not 0 <= index < len(accs):
            raise GltfError(f"{self.name}: accessor {index} does not exist")
        a = accs[index]
        if type_ is not None and a["type"] != type_:
            raise GltfError(f"{self.name}: accessor {index} is {a['type']}, {type_} is needed here")
        dtype = np.dtype(COMPONENT_DTYPES[a["componentType"]])
        n, count = _COMPONENTS[a["type"]], a["count"]
        # every size is checked before anything is allocated: a count of 2^31 is an answer, not an allocation
        if count * n * dtype.itemsize > self.max_bytes:
            raise LimitExceeded(
                f"{self.name}: accessor {index} holds {count * n * dtype.itemsize} bytes, more than the limit of"
                f" {self.max_bytes} (max_bytes)",
                "max_bytes",
                self.max_bytes,
            )
        if "bufferView" in a:
            v = self.json["bufferViews"][a["bufferView"]]
            stride = v.get("byteStride") or dtype.itemsize * n
            off = a.get("byteOffset", 0)
            if count and off + stride * (count - 1) + dtype.itemsize * n > v["byteLength"]:
                raise GltfError(f"{self.name}: accessor {index} runs past its bufferView")
            data = self.buffer_view(a["bufferView"])
        out = np.zeros((count, n), dtype)
        if "bufferView" in a:
            raw = np.frombuffer(data, np.uint8)
            rows = raw[off : off + stride * (count - 1) + dtype.itemsize * n] if count else raw[:0]
            if count:
                out = (
                    np.lib.stride_tricks.as_strided(rows, shape=(count, dtype.itemsize * n), strides=(stride, 1))
                    .copy()
                    .view(dtype)
                    .reshape(count, n)
                )
        if "sparse" in a:
            s = a["sparse"]
            idx_dtype = np.dtype(COMPONENT_DTYPES[s["indices"]["componentType"]])
            iv = self.buffer_view(s["indices"]["bufferView"])
            vv = self.buffer_view(s["values"]["bufferView"])
            k, ioff, voff = s["count"], s["indices"].get("byteOffset", 0), s["values"].get("byteOffset", 0)
            if ioff + k * idx_dtype.itemsize > len(iv) or voff + k * n * dtype.itemsize > len(vv):
                raise GltfError(f"{self.name}: accessor {index}: sparse data runs past its bufferViews")
            ids = np.frombuffer(iv, idx_dtype, k, ioff).astype(np.int64)
            if k and int(ids.max()) >= count:
                raise GltfError(f"{self.name}: accessor {index}: a sparse index is past its count {count}")
            vals = np.frombuffer(vv, dtype, k * n, voff).reshape(-1, n)
            out = out.copy()
            out[ids] = vals
        if a.get("normalized") and dtype.kind in "iu":
            info = np.iinfo(dtype)
            out = np.maximum(out.astype(np.float64) / info.max, -1.0).astype(np.float32)
        return out.reshape(count) if n == 1 else out

    def image_file(self, index: int) -> Path | None:
        """The file image ``index`` names by a relative URI, if it is one on disk."""
        im = self.json.get("images", [])[index] if 0 <= index < len(self.json.get("images", [])) else {}
        uri = im.get("uri", "")
        if not uri or not isinstance(uri, str) or uri.startswith("data:") or self.base is None:
            return None
        return resolve_uri(self.base, uri, self.name)

    def image(self, index: int) -> tuple[bytes, str, str]:
        """(bytes, file suffix, name) of image ``index``."""
        imgs = self.json.get("images", [])
        if not 0 <= index < len(imgs):
            raise GltfError(f"{self.name}: image {index} does not exist")
        im = imgs[index]
        mime = im.get("mimeType", "")
        if "bufferView" in im:
            data, name = self.buffer_view(im["bufferView"]), f"image {index} (bufferView {im['bufferView']})"
        elif "uri" in im:
            uri = im["uri"]
            data = self._resolve(uri)
            name = uri if not uri.startswith("data:") else f"image {index} (data URI)"
            if uri.startswith("data:") and not mime:
                mime = uri[5:].split(";", 1)[0]
        else:
            raise GltfError(f"{self.name}: image {index} has neither uri nor bufferView")
        suffix = {"image/png": ".png", "image/jpeg": ".jpg", "image/ktx2": ".ktx2", "image/webp": ".webp"}.get(mime)
        if suffix is None:
            suffix = Path(urllib.parse.unquote(im.get("uri", ""))).suffix or ".png"
        return data, suffix, name

    # ---- writing ---------------------------------------------------------------------
    def add_data(self, data: bytes, *, target_buffer: int | None = None) -> int:
        """Appends ``data`` (4-byte aligned) to a buffer of its own and returns its bufferView."""
        if target_buffer is None:
            target_buffer = self._own_buffer()
        buf = self.buffers[target_buffer]
        buf += bytes(-len(buf) % 4)
        view = {"buffer": target_buffer, "byteOffset": len(buf), "byteLength": len(data)}
        buf += data
        self.json["buffers"][target_buffer]["byteLength"] = len(buf)
        self.json.setdefault("bufferViews", []).append(view)
        return len(self.json["bufferViews"]) - 1

    def add_accessor(self, view: int, component_type: int, count: int, type_: str = "SCALAR") -> int:
        acc = {"bufferView": view, "componentType": component_type, "count": count, "type": type_}
        self.json.setdefault("accessors", []).append(acc)
        return len(self.json["accessors"]) - 1

    def use_extension(self, name: str) -> None:
        used = self.json.setdefault("extensionsUsed", [])
        if name not in used:
            used.append(name)

    def _own_buffer(self) -> int:
        for i, b in enumerate(self.json.setdefault("buffers", [])):
            if b.get("extras", {}).get("microbake"):
                return i
        self.json["buffers"].append({"byteLength": 0, "extras": {"microbake": True}})
        self.buffers.append(bytearray())
        return len(self.buffers) - 1

    def save(self, path: str | os.PathLike[str]) -> list[Path]:
        """Writes .glb or .gltf by the suffix (atomically); returns the files written."""
        p = Path(path)
        if p.suffix.lower() == ".glb":
            data = self.to_glb()
            atomic_write(p, data)
            return [p]
        if p.suffix.lower() != ".gltf":
            raise GltfError(f"cannot save {p}: the name must end in .gltf or .glb")
        doc = copy.deepcopy(self.json)
        written: list[Path] = []
        for i, b in enumerate(doc.get("buffers", [])):
            if b.get("extras", {}).get("microbake") or "uri" not in b:
                # new data (or a GLB's BIN buffer): a file beside the output
                name = f"{p.stem}.bin" if b.get("extras", {}).get("microbake") else f"{p.stem}.buffer{i}.bin"
                b["uri"] = urllib.parse.quote(name)
                if set(b.get("extras", {})) == {"microbake"}:
                    del b["extras"]
                atomic_write(p.parent / name, bytes(self.buffers[i]))
                written.append(p.parent / name)
        originals = [b for b in self.json.get("buffers", []) if "uri" in b and not b.get("extras", {}).get("microbake")]
        for item in originals + self.json.get("images", []):
            uri = item.get("uri")
            if not uri or uri.startswith("data:") or self.base is None:
                continue
            src = resolve_uri(self.base, uri, self.name)  # also keeps dst inside p.parent
            dst = p.parent / urllib.parse.unquote(uri)
            if src.resolve() != dst.resolve() and not any(dst == w for w in written):
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
                written.append(dst)
        atomic_write(p, json.dumps(doc, indent=2).encode())
        return [p, *written]

    def used_images(self) -> list[int]:
        """The images some texture names (``source``, or an extension's, e.g. EXT_texture_webp)."""
        n = len(self.json.get("images", []))
        used = set()
        for t in self.json.get("textures", []):
            for ref in [t, *t.get("extensions", {}).values()]:
                if isinstance(ref, dict) and isinstance(ref.get("source"), int) and 0 <= ref["source"] < n:
                    used.add(ref["source"])
        return sorted(used)

    def to_glb(self) -> bytes:
        """One self-contained binary glTF: every buffer, and every image a texture uses, in the
        BIN chunk. Images no texture names are dropped (the textures renumbered)."""
        doc = copy.deepcopy(self.json)
        used = self.used_images()
        if "images" in doc and len(used) != len(doc["images"]):
            new = {old: k for k, old in enumerate(used)}
            for t in doc.get("textures", []):
                for ref in [t, *t.get("extensions", {}).values()]:
                    if isinstance(ref, dict) and isinstance(ref.get("source"), int) and ref["source"] in new:
                        ref["source"] = new[ref["source"]]
            doc["images"] = [doc["images"][old] for old in used]
            if not doc["images"]:
                del doc["images"]
        bin_ = bytearray()
        starts = []
        for i in range(len(self.buffers)):
            bin_ += bytes(-len(bin_) % 8)
            starts.append(len(bin_))
            bin_ += self.buffers[i]
        for v in doc.get("bufferViews", []):
            v["byteOffset"] = starts[v["buffer"]] + v.get("byteOffset", 0)
            v["buffer"] = 0
        for k, im in zip(used, doc.get("images", []), strict=True):
            if "uri" in im:
                data, suffix, _ = self.image(k)
                bin_ += bytes(-len(bin_) % 8)
                doc.setdefault("bufferViews", []).append(
                    {"buffer": 0, "byteOffset": len(bin_), "byteLength": len(data)}
                )
                bin_ += data
                im["bufferView"] = len(doc["bufferViews"]) - 1
                im["mimeType"] = im.get("mimeType") or {".jpg": "image/jpeg", ".jpeg": "image/jpeg"}.get(
                    suffix.lower(), "image/png"
                )
                del im["uri"]
        bin_ += bytes(-len(bin_) % 4)
        doc["buffers"] = [{"byteLength": len(bin_)}] if bin_ else []
        if not bin_:
            doc.pop("buffers")
        js = json.dumps(doc, separators=(",", ":")).encode()
        js += b" " * (-len(js) % 4)
        total = 12 + 8 + len(js) + (8 + len(bin_) if bin_ else 0)
        out = struct.pack("<III", _GLB_MAGIC, 2, total) + struct.pack("<II", len(js), _JSON_CHUNK) + js
        if bin_:
            out += struct.pack("<II", len(bin_), _BIN_CHUNK) + bytes(bin_)
        return out


def load_bytes(data: bytes, *, name: str = "glTF", base: Path | None = None, max_bytes: int = MAX_BYTES) -> Document:
    """A .glb or .gltf held in memory; ``base`` resolves its relative URIs. ``max_bytes``:
    the most the document and the buffers it reads may hold, and the largest accessor
    (:class:`~microbake.errors.LimitExceeded` before reading or allocating more)."""
    if len(data) > max_bytes:
        raise LimitExceeded(
            f"{name}: {len(data)} bytes, more than the limit of {max_bytes} (max_bytes)", "max_bytes", max_bytes
        )
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise GltfError(f"{name}: truncated GLB header")
        _magic, version, length = struct.unpack_from("<III", data)
        if version != 2:
            raise GltfError(f"{name}: GLB version {version}, only 2 is supported")
        if length > len(data):
            raise GltfError(f"{name}: GLB says {length} bytes, the file has {len(data)}")
        pos, js, bin_ = 12, None, None
        while pos + 8 <= length:
            clen, ctype = struct.unpack_from("<II", data, pos)
            chunk = data[pos + 8 : pos + 8 + clen]
            if ctype == _JSON_CHUNK and js is None:
                js = chunk
            elif ctype == _BIN_CHUNK and bin_ is None:
                bin_ = chunk
            pos += 8 + clen
        if js is None:
            raise GltfError(f"{name}: GLB without a JSON chunk")
        doc_json = _parse_json(js, name)
        doc = Document(doc_json, [], base, name, max_bytes, len(data))
        for i, b in enumerate(doc_json.get("buffers", [])):
            if "uri" in b:
                doc.buffers.append(bytearray(doc._resolve(b["uri"])))
            elif i == 0 and bin_ is not None:
                doc.buffers.append(bytearray(bin_))
            else:
                raise GltfError(f"{name}: buffer {i} has no uri and is not the GLB's BIN chunk")
        _check_image_uris(doc)
        return doc
    doc = Document(_parse_json(data, name), [], base, name, max_bytes, len(data))
    for i, b in enumerate(doc.json.get("buffers", [])):
        if "uri" not in b:
            raise GltfError(f"{name}: buffer {i} has no uri (only a .glb may have one)")
        doc.buffers.append(bytearray(doc._resolve(b["uri"])))
    _check_image_uris(doc)
    return doc


def _check_image_uris(doc: Document) -> None:
    """Every external image resolves inside the folder, used or not: a refused uri is named
    when the document is read, not when (or whether) a later step reads that image."""
    for im in doc.json.get("images", []):
        uri = im.get("uri") if isinstance(im, dict) else None
        if uri is not None and not (isinstance(uri, str) and uri.startswith("data:")):
            resolve_uri(doc.base, uri, doc.name)


def _parse_json(data: bytes, name: str) -> dict[str, Any]:
    try:
        js = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise GltfError(f"{name}: not glTF JSON ({e})") from None
    if not isinstance(js, dict) or "asset" not in js:
        raise GltfError(f"{name}: not a glTF document (no 'asset')")
    _check_structure(js, name)
    return js


# ---- structure: every index a reader follows, checked once when the document is read ----
def _int(v: Any) -> TypeGuard[int]:
    return isinstance(v, int) and not isinstance(v, bool)


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_structure(js: dict[str, Any], name: str) -> None:
    """Raises :class:`GltfError` for the first reference that does not resolve or field of
    the wrong type among those the readers use: a bad input is answered as a bad input
    (not an IndexError, KeyError or TypeError later, recorded as a server fault)."""

    def fail(where: str, what: str) -> None:
        raise GltfError(f"{name}: {where}: {what}")

    def array(key: str) -> list[Any]:
        v = js.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            fail(key, "must be an array of objects")
        return v  # type: ignore[no-any-return]

    def ref(obj: dict[str, Any], key: str, target: str, where: str, required: bool = False) -> None:
        if key not in obj:
            if required:
                fail(where, f"has no {key}")
            return
        v = obj[key]
        if not _int(v) or not 0 <= v < len(js.get(target, [])):
            fail(where, f"{key} {v!r} names no {target[:-1]} (there are {len(js.get(target, []))})")

    def count(obj: dict[str, Any], key: str, where: str, required: bool = False, low: int = 0) -> None:
        if key not in obj:
            if required:
                fail(where, f"has no {key}")
            return
        if not _int(obj[key]) or obj[key] < low:
            fail(where, f"{key} must be an integer >= {low}, not {obj[key]!r}")

    for key in ("buffers", "bufferViews", "accessors", "images", "samplers", "textures", "materials", "meshes"):
        array(key)
    for key in ("buffers", "images"):
        for i, item in enumerate(js.get(key, [])):
            if "uri" in item and not isinstance(item["uri"], str):
                fail(f"{key[:-1]} {i}", f"uri must be a string, not {item['uri']!r}")
    for i, b in enumerate(js.get("buffers", [])):
        count(b, "byteLength", f"buffer {i}")
    for i, v in enumerate(js.get("bufferViews", [])):
        where = f"bufferView {i}"
        ref(v, "buffer", "buffers", where, required=True)
        count(v, "byteLength", where, required=True)
        count(v, "byteOffset", where)
        count(v, "byteStride", where, low=1)
    for i, a in enumerate(js.get("accessors", [])):
        where = f"accessor {i}"
        if not _int(a.get("componentType")) or a["componentType"] not in COMPONENT_DTYPES:
            fail(where, f"componentType {a.get('componentType')!r} is not one of {sorted(COMPONENT_DTYPES)}")
        if not isinstance(a.get("type"), str) or a["type"] not in _COMPONENTS:
            fail(where, f"type {a.get('type')!r} is not one of {sorted(_COMPONENTS)}")
        count(a, "count", where, required=True)
        ref(a, "bufferView", "bufferViews", where)
        count(a, "byteOffset", where)
        if "sparse" in a:
            sp = a["sparse"]
            if (
                not isinstance(sp, dict)
                or not isinstance(sp.get("indices"), dict)
                or not isinstance(sp.get("values"), dict)
            ):
                fail(where, "sparse needs indices and values objects")
            count(sp, "count", f"{where} sparse", required=True)
            for part in ("indices", "values"):
                ref(sp[part], "bufferView", "bufferViews", f"{where} sparse {part}", required=True)
                count(sp[part], "byteOffset", f"{where} sparse {part}")
            if not _int(sp["indices"].get("componentType")) or sp["indices"]["componentType"] not in (5121, 5123, 5125):
                fail(where, f"sparse indices componentType {sp['indices'].get('componentType')!r}")
    for i, im in enumerate(js.get("images", [])):
        ref(im, "bufferView", "bufferViews", f"image {i}")
        if "mimeType" in im and not isinstance(im["mimeType"], str):
            fail(f"image {i}", "mimeType must be a string")
    for i, smp in enumerate(js.get("samplers", [])):
        for key in ("wrapS", "wrapT", "magFilter", "minFilter"):
            if key in smp and not _int(smp[key]):
                fail(f"sampler {i}", f"{key} must be an integer, not {smp[key]!r}")
    for i, t in enumerate(js.get("textures", [])):
        ref(t, "source", "images", f"texture {i}")
        ref(t, "sampler", "samplers", f"texture {i}")
        if not isinstance(t.get("extensions", {}), dict):
            fail(f"texture {i}", "extensions must be an object")
    for i, m in enumerate(js.get("materials", [])):
        _check_material(m, f"material {i}", len(js.get("textures", [])), fail)
    for i, mesh in enumerate(js.get("meshes", [])):
        prims = mesh.get("primitives", [])
        if not isinstance(prims, list) or not all(isinstance(p, dict) for p in prims):
            fail(f"mesh {i}", "primitives must be an array of objects")
        for k, prim in enumerate(prims):
            where = f"mesh {i} primitive {k}"
            attrs = prim.get("attributes", {})
            if not isinstance(attrs, dict):
                fail(where, "attributes must be an object")
            for attr in attrs:
                ref(attrs, attr, "accessors", f"{where} attribute {attr}")
            ref(prim, "indices", "accessors", where)
            ref(prim, "material", "materials", where)
            count(prim, "mode", where)


def _check_material(m: dict[str, Any], where: str, textures: int, fail: Any) -> None:
    if "alphaMode" in m and not isinstance(m["alphaMode"], str):
        fail(where, f"alphaMode must be a string, not {m['alphaMode']!r}")
    if "alphaCutoff" in m and not _num(m["alphaCutoff"]):
        fail(where, f"alphaCutoff must be a number, not {m['alphaCutoff']!r}")
    pbr = m.get("pbrMetallicRoughness", {})
    if not isinstance(pbr, dict):
        fail(where, "pbrMetallicRoughness must be an object")
    factor = pbr.get("baseColorFactor", [1, 1, 1, 1])
    if not isinstance(factor, list) or len(factor) != 4 or not all(_num(x) for x in factor):
        fail(where, f"baseColorFactor must be 4 numbers, not {factor!r}")
    if "baseColorTexture" not in pbr:
        return
    tex = pbr["baseColorTexture"]
    if not isinstance(tex, dict):
        fail(where, "baseColorTexture must be an object")
    index = tex.get("index")
    if not _int(index) or not 0 <= index < textures:
        fail(where, f"baseColorTexture index {index!r} names no texture (there are {textures})")
    if "texCoord" in tex and (not _int(tex["texCoord"]) or tex["texCoord"] < 0):
        fail(where, f"baseColorTexture texCoord must be an integer >= 0, not {tex['texCoord']!r}")
    ext = tex.get("extensions", {})
    if not isinstance(ext, dict):
        fail(where, "baseColorTexture extensions must be an object")
    tt = ext.get("KHR_texture_transform", {})
    if not isinstance(tt, dict):
        fail(where, "KHR_texture_transform must be an object")
    for key in ("offset", "scale"):
        if key in tt and (not isinstance(tt[key], list) or len(tt[key]) != 2 or not all(_num(x) for x in tt[key])):
            fail(where, f"KHR_texture_transform {key} must be 2 numbers, not {tt[key]!r}")
    if "rotation" in tt and not _num(tt["rotation"]):
        fail(where, f"KHR_texture_transform rotation must be a number, not {tt['rotation']!r}")
    if "texCoord" in tt and (not _int(tt["texCoord"]) or tt["texCoord"] < 0):
        fail(where, f"KHR_texture_transform texCoord must be an integer >= 0, not {tt['texCoord']!r}")


def load(path: str | os.PathLike[str], *, name: str | None = None, max_bytes: int = MAX_BYTES) -> Document:
    """A .gltf / .glb file; its external files are read from its folder only (``resolve_uri``).
    ``name``: what messages call it (default: the path)."""
    p = Path(path)
    label = str(p) if name is None else name
    try:
        st = os.stat(p)
        if not stat.S_ISREG(st.st_mode):  # before open: opening a FIFO blocks
            raise GltfError(f"cannot read {label}: not a regular file")
        if st.st_size > max_bytes:
            raise LimitExceeded(
                f"{label}: {st.st_size} bytes, more than the limit of {max_bytes} (max_bytes)", "max_bytes", max_bytes
            )
        with open(p, "rb") as f:
            data = f.read()
    except OSError as e:
        raise GltfError(f"cannot read {label}: {e.strerror}") from None
    return load_bytes(data, name=label, base=p.parent, max_bytes=max_bytes)


# The self-check lives in its own module (it reads what this one writes); imported last,
# since it uses this module's reader parts.
from microbake._gltf_check import OMM_EXTENSION, check  # noqa: E402
