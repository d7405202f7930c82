"""The omm pipeline's limits on its own inputs: zip bombs and member counts, pixels and
triangles; each refusal names the setting that raises the limit."""

from __future__ import annotations

import struct
import zipfile
from pathlib import Path

import pytest

from microbake.api.models import normalise_params
from microbake.worker.pipeline import InputLimits, JobInputError, run_pipeline

from ..input_assets import png_header, quad_gltf, zip_bomb


@pytest.fixture(scope="module")
def gib_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return zip_bomb(tmp_path_factory.mktemp("bomb") / "bomb.zip")


def _run(tmp_path: Path, files: dict[str, Path], names: dict[str, str], limits: InputLimits) -> None:
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    run_pipeline("omm", files, names, normalise_params("omm", {"level": 2}), work, lambda p, s: None, limits)


def test_a_zip_declaring_1_gib_is_refused_before_extracting(tmp_path: Path, gib_zip: Path) -> None:
    assert gib_zip.stat().st_size < 8 << 20
    with pytest.raises(JobInputError, match=r"1073741\d+ bytes unpacked.*MICROBAKE_MAX_UNPACKED_BYTES"):
        _run(tmp_path, {"mesh": gib_zip}, {"mesh": "bomb.zip"}, InputLimits(max_unpacked_bytes=256 << 20))
    written = sum(f.stat().st_size for f in (tmp_path / "work").rglob("*") if f.is_file())
    assert written < 1 << 20


def test_a_zip_lying_about_its_sizes_is_stopped_while_extracting(tmp_path: Path) -> None:
    """The declared sizes say 1000 bytes; the member inflates to 64 MiB: extraction stops at
    the limit (or at zipfile's own CRC/size check), never writes the whole member."""
    bomb = zip_bomb(tmp_path / "lie.zip", member_bytes=64 << 20)
    data = bytearray(bomb.read_bytes())
    # rewrite every uncompressed size of the zeros member (local header, zip64 extra, central directory)
    name = b"scene/zeros0.bin"
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):
        at = data.find(sig)
        while at >= 0:
            off_name = at + (30 if sig == b"PK\x03\x04" else 46)
            if data[off_name : off_name + len(name)] == name:
                size_at = at + (22 if sig == b"PK\x03\x04" else 24)
                if struct.unpack_from("<I", data, size_at)[0] != 0xFFFFFFFF:
                    struct.pack_into("<I", data, size_at, 1000)
                extra_len_at = at + (28 if sig == b"PK\x03\x04" else 30)
                (extra_len,) = struct.unpack_from("<H", data, extra_len_at)
                extra = off_name + len(name)
                pos = extra
                while pos < extra + extra_len:
                    tag, size = struct.unpack_from("<HH", data, pos)
                    if tag == 1:  # zip64: uncompressed size first
                        struct.pack_into("<Q", data, pos + 4, 1000)
                    pos += 4 + size
            at = data.find(sig, at + 4)
    bomb.write_bytes(bytes(data))
    assert zipfile.ZipFile(bomb).getinfo("scene/zeros0.bin").file_size == 1000
    with pytest.raises(JobInputError, match=r"zip|MICROBAKE_MAX_UNPACKED_BYTES"):
        _run(tmp_path, {"mesh": bomb}, {"mesh": "lie.zip"}, InputLimits(max_unpacked_bytes=8 << 20))
    written = sum(f.stat().st_size for f in (tmp_path / "work").rglob("*") if f.is_file())
    assert written <= 8 << 20


def test_zip_member_count_is_bounded(tmp_path: Path) -> None:
    many = tmp_path / "many.zip"
    with zipfile.ZipFile(many, "w") as z:
        for k in range(20):
            z.writestr(f"scene/f{k}.txt", "x")
    with pytest.raises(JobInputError, match=r"20 members.*MICROBAKE_MAX_ZIP_MEMBERS"):
        _run(tmp_path, {"mesh": many}, {"mesh": "many.zip"}, InputLimits(max_zip_members=10))


def test_pixels_and_triangles_name_their_settings(tmp_path: Path) -> None:
    obj = tmp_path / "m.obj"
    obj.write_text("vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nf 1/1 2/2 3/3\nf 2/2 4/4 3/3\n")
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_header(30000, 30000))
    with pytest.raises(JobInputError, match=r"900000000 pixels.*MICROBAKE_MAX_IMAGE_PIXELS"):
        _run(tmp_path, {"mesh": obj, "texture": bomb}, {"mesh": "m.obj", "texture": "bomb.png"}, InputLimits())
    path = quad_gltf(tmp_path / "asset")
    with pytest.raises(JobInputError, match="MICROBAKE_MAX_TRIANGLES"):
        files = {"mesh": path, **{f"files/{u}": path.parent / u for u in ("quad.bin", "alpha.png")}}
        _run(tmp_path, files, {"mesh": "quad.gltf"}, InputLimits(max_triangles=1))
