"""Hostile input: the parser never crashes and always says why."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from microbake import bary

BASE = "bary/valid/disp_r11_bird_lvl2_2tri_meshprops.bary"


@pytest.fixture(scope="module")
def good(vectors: Path) -> bytes:
    return (vectors / BASE).read_bytes()


def test_every_truncation_is_reported(good: bytes) -> None:
    for n in range(len(good)):
        problems = bary.validate(good[:n])
        assert problems, n
        assert any(p.severity == "error" for p in problems), n
        with pytest.raises(bary.BaryError):
            bary.from_bytes(good[:n])


def test_empty_and_tiny() -> None:
    assert [p.code for p in bary.validate(b"")] == ["file_too_small"]
    assert [p.code for p in bary.validate(b"\xab" * 39)] == ["file_too_small"]
    assert [p.code for p in bary.validate(b"\0" * 40)] == ["magic"]


def patch(data: bytes, offset: int, fmt: str, value: int) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


@pytest.mark.parametrize(
    ("offset", "fmt", "value", "code"),
    [
        (32, "<Q", 2**64 - 64, "property_table"),  # huge table length
        (24, "<Q", 2**63, "property_table"),  # table offset far outside
        (56, "<Q", 2**64 - 8, "property_offset"),  # Groups byte offset wraps
        (64, "<Q", 2**64 - 1, "property_bounds"),  # Groups byte length huge
        (16, "<Q", 2**64 - 1, "file_size"),  # totalByteSize huge
        (72, "<I", 1, "supercompression"),
    ],
)
def test_huge_fields(good: bytes, offset: int, fmt: str, value: int, code: str) -> None:
    codes = {p.code for p in bary.validate(patch(good, offset, fmt, value))}
    assert code in codes


def test_duplicate_standard_property(good: bytes) -> None:
    # Make table entry 1 (Triangles) claim the Groups id.
    b = bytearray(good)
    b[104:120] = b[40:56]
    codes = [p.code for p in bary.validate(bytes(b))]
    assert "duplicate_property" in codes
    assert "missing_property" in codes  # Triangles is now absent


def test_group_and_triangle_fields_out_of_range(vectors: Path) -> None:
    data = (vectors / "bary/valid/disp_r11_bird_lvl2_2tri.bary").read_bytes()
    # Group at 296: triangleFirst, triangleCount, valueFirst, valueCount, min, max
    codes = {p.code for p in bary.validate(patch(data, 296 + 4, "<I", 2**32 - 1))}
    assert "group_range" in codes
    codes = {p.code for p in bary.validate(patch(data, 296 + 20, "<I", 99))}
    assert "subdiv_level" in codes
    # Triangle 0 at 352: valuesOffset, level (u16), block format (u16)
    codes = {p.code for p in bary.validate(patch(data, 352 + 4, "<H", 40))}
    assert "subdiv_level" in codes
    codes = {p.code for p in bary.validate(patch(data, 352 + 6, "<H", 3))}
    assert codes == {"uncompressed_block_format"}
    # An R11 value above 2047
    codes = {p.code for p in bary.validate(patch(data, 392, "<H", 4000))}
    assert codes == {"r11_range"}
    # min > max in TriangleMinMaxs (first pair at 468)
    codes = {p.code for p in bary.validate(patch(data, 468, "<H", 1900))}
    assert codes == {"minmax_order"}


def test_histogram_counts_are_checked(vectors: Path) -> None:
    data = (vectors / "bary/valid/opacity_2bit_bird_lvl3_2tri.bary").read_bytes()
    bad = patch(data, 488, "<I", 3)  # HistogramEntry count 2 -> 3
    problems = bary.validate(bad)
    assert [(p.code, p.severity) for p in problems] == [("histogram_count", "strict")]
    assert problems[0].value == 3 and problems[0].expected == 2
    gone = patch(data, 500 + 4, "<I", 5)  # GroupHistograms entryCount past the entries
    assert "histogram_range" in {p.code for p in bary.validate(gone)}


def test_unknown_properties_are_kept(vectors: Path) -> None:
    f = bary.open(vectors / "bary/valid/disp_r11_bird_lvl2_2tri.bary")
    assert f.values is not None
    data = bary.build(
        values=f.values,
        value_format=bary.Format.R11_UNORM_PACK16,
        value_layout=2,
        value_frequency=1,
        groups=f.groups,
        triangles=f.triangles,
        min_maxs=f.triangle_min_maxs,
        extra=[((7, 7, 7, 7), b"hello"), ((7, 7, 7, 7), b"again")],
    )
    problems = bary.validate(data)
    assert [p.code for p in problems] == ["duplicate_id"]
    g = bary.from_bytes(data)
    assert [bytes(p.payload) for p in g.properties if p.name is None] == [b"hello", b"again"]
    assert g.to_bytes() == data


def test_zero_size_elements_with_a_huge_count_are_rejected() -> None:
    # Found by libFuzzer: elementByteSize 0 with elementCount 2^32-1 "fits" an empty payload,
    # and the min/max scan then looped 2^31 times.
    from microbake.bary import STD_IDS, ElementInfo, Property, _serialize

    empty = np.zeros(0, np.uint8)
    info = ElementInfo(0, 0xFFFFFFFF, 0, 4).to_bytes()
    data = _serialize(
        [
            Property(STD_IDS["Groups"], "Groups", b"", empty, 1),
            Property(STD_IDS["Triangles"], "Triangles", b"", empty, 1),
            Property(STD_IDS["TriangleMinMaxs"], "TriangleMinMaxs", info, empty, 4),
        ]
    )
    problems = bary.validate(data)
    assert ("property_size", "TriangleMinMaxs") in {(p.code, p.property) for p in problems}
