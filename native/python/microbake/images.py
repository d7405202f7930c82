"""Images through OpenImageIO: alpha channels for the opacity baker, PNG previews.

Any format OpenImageIO reads works (PNG, JPEG, TGA, TIFF, EXR, and DDS with the BCn
formats it decodes). 8- and 16-bit images become value / 255 (or / 65535) exactly, so a
baker sees the same alpha as a shader sampling the UNORM texture; float images stay as
they are. Row 0 is the top image row.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from microbake.errors import InputError, LimitExceeded

__all__ = ["MAX_PIXELS", "Alpha", "ImageError", "load_alpha", "load_alpha_bytes", "mip_chain", "save_png"]

MAX_PIXELS = 1 << 28  # default of load_alpha's max_pixels: 16384^2


class ImageError(InputError):
    """An image that cannot be read or written."""


@dataclasses.dataclass(frozen=True)
class Alpha:
    """``alpha``: (height, width) float32 in 0..1; ``has_alpha``: the image had an alpha
    channel (else ``alpha`` is all ones); ``channel``: the channel that was read;
    ``alpha_u8``: the same values as the image's bytes (alpha = byte / 255) when it is 8-bit,
    which the baker compares with the cutoff exactly (``alpha`` is their float32 rounding)."""

    alpha: npt.NDArray[np.float32]
    has_alpha: bool
    channel: int
    source: str
    alpha_u8: npt.NDArray[np.uint8] | None = None


def _oiio() -> Any:
    import OpenImageIO as oiio  # imported on use: the codec modules do not need it

    return oiio


def load_alpha(
    path: str | os.PathLike[str], channel: int | None = None, *, max_pixels: int = MAX_PIXELS, name: str | None = None
) -> Alpha:
    """The alpha channel of an image file (or ``channel``, counted from 0).

    ``max_pixels``: the header's width x height x depth is checked against it before any
    pixel is decoded (:class:`~microbake.errors.LimitExceeded`): a 3.5 MB PNG may declare
    30000^2 pixels, 10 GB once decoded. ``name``: what messages call the file (default: the path).
    """
    oiio = _oiio()
    p = str(path)
    label = p if name is None else name
    if not Path(p).is_file():
        raise ImageError(f"cannot read texture {label}: no such file")
    header = oiio.ImageInput.open(p)
    if header is None:
        raise ImageError(f"cannot read texture {label}: {_reason(oiio.geterror(), p, label)}")
    hs = header.spec()
    header.close()
    pixels = int(hs.width) * int(hs.height) * max(int(hs.depth), 1)
    if pixels > max_pixels:
        raise LimitExceeded(
            f"texture {label} declares {hs.width}x{hs.height} = {pixels} pixels, more than the limit of"
            f" {max_pixels} (max_pixels)",
            "max_pixels",
            max_pixels,
        )
    # Only alpha is read, and associating the colours with it (what OpenImageIO does by
    # default on reading unassociated data, such as PNG's) never changes alpha itself: skip
    # that pass (alpha is identical; the saving is in docs/benchmarks.md).
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    buf = oiio.ImageBuf(p, 0, 0, config)
    if buf.has_error:
        raise ImageError(f"cannot read texture {label}: {_reason(buf.geterror(), p, label)}")
    spec = buf.spec()
    ch = spec.alpha_channel if channel is None else channel
    if ch >= spec.nchannels:
        raise ImageError(f"texture {label} has {spec.nchannels} channels, channel {ch} asked for")
    if ch < 0:
        return Alpha(np.ones((spec.height, spec.width), np.float32), False, -1, label)
    base = str(spec.format).lower()
    u8 = None
    if base in ("uint8", "uint16"):
        px = buf.get_pixels(oiio.UINT8 if base == "uint8" else oiio.UINT16)
        scale = np.float32(255 if base == "uint8" else 65535)
        a = px[:, :, ch].astype(np.float32) / scale
        if base == "uint8":
            u8 = np.ascontiguousarray(px[:, :, ch], np.uint8)
    else:
        a = np.asarray(buf.get_pixels(oiio.FLOAT)[:, :, ch], np.float32)
    if buf.has_error:
        raise ImageError(f"cannot decode texture {label}: {_reason(buf.geterror(), p, label)}")
    return Alpha(np.ascontiguousarray(a), True, ch, label, u8)


def _reason(message: str, path: str, label: str) -> str:
    """OpenImageIO's message with the file's path as the caller names it (a temporary
    folder or a server's work folder says nothing to the sender, and is not theirs to see)."""
    return message.strip().replace(path, label) or "unsupported format"


def load_alpha_bytes(
    data: bytes, suffix: str, name: str, channel: int | None = None, *, max_pixels: int = MAX_PIXELS
) -> Alpha:
    """The same, for an image held in memory (e.g. a glTF bufferView); ``suffix`` such as
    ".png" tells OpenImageIO the format."""
    with tempfile.TemporaryDirectory(prefix="microbake-img-") as d:
        f = Path(d) / f"image{suffix}"
        f.write_bytes(data)
        return load_alpha(f, channel, max_pixels=max_pixels, name=name)


def mip_chain(alpha: npt.NDArray[np.float32], count: int) -> list[npt.NDArray[np.float32]]:
    """Mips 0..count-1 by 2x2 box filtering (odd sizes repeat their last row / column)."""
    out = [alpha]
    a = alpha.astype(np.float64)
    for _ in range(count - 1):
        if a.shape[0] == 1 and a.shape[1] == 1:
            break
        if a.shape[0] % 2:
            a = np.vstack([a, a[-1:]])
        if a.shape[1] % 2:
            a = np.hstack([a, a[:, -1:]])
        a = 0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2])
        out.append(a.astype(np.float32))
    return out


def save_png(path: str | os.PathLike[str], rgba: npt.NDArray[np.uint8]) -> None:
    """Writes an (H, W, 4) uint8 image as PNG."""
    oiio = _oiio()
    h, w, c = rgba.shape
    spec = oiio.ImageSpec(w, h, c, oiio.UINT8)
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise ImageError(f"cannot write {path}: {oiio.geterror().strip()}")
    ok = out.write_image(np.ascontiguousarray(rgba))
    out.close()
    if not ok:
        raise ImageError(f"cannot write {path}: {out.geterror().strip()}")
