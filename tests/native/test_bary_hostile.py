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
    assert codes == {"r11_range", "minmax_decoded"}  # 4000 is outside its triangle's min/max too
    # min > max in TriangleMinMaxs (first pair at 468)
    codes = {p.code for p in bary.validate(patch(data, 468, "<H", 1900))}
    assert codes == {"minmax_order", "minmax_decoded"}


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


def dispc1_file(block: bytes, level: int, fmt: int, min_max: tuple[int, int]) -> bytes:
    """One DispC1 triangle in a file NVIDIA's rules accept."""
    return bary.build(
        values=np.frombuffer(block, np.uint8),
        value_format=bary.Format.DISPC1_R11_UNORM_BLOCK,
        value_layout=bary.ValueLayout.BIRD_CURVE,
        value_frequency=bary.ValueFrequency.PER_VERTEX,
        groups=[(0, 1, 0, len(block), level, level, (0, 0, 0, 0), (1, 1, 1, 1))],
        triangles=[(0, level, fmt)],
        min_maxs=[min_max],
        histogram_entries=[(1, level, fmt)],
        group_histograms=[(0, 1)],
    )


def test_a_file_without_triangles_is_an_error() -> None:
    # NVIDIA's validator and loader reject it (e.g. an opacity bake whose every triangle became a
    # special index): an error, not only a strict problem
    data = bary.build(
        values=np.zeros(4, np.uint8),
        value_format=bary.Format.OPAC1_RX_UINT_BLOCK,
        value_layout=bary.ValueLayout.BIRD_CURVE,
        value_frequency=bary.ValueFrequency.PER_TRIANGLE,
        groups=np.zeros(0, bary.GROUP_DTYPE),
        triangles=np.zeros(0, bary.TRIANGLE_DTYPE),
        histogram_entries=np.zeros(0, bary.HISTOGRAM_ENTRY_DTYPE),
        group_histograms=np.zeros(0, bary.GROUP_HISTOGRAM_DTYPE),
    )
    problems = bary.validate(data)
    assert [(p.code, p.severity) for p in problems if p.code == "no_triangles"] == [("no_triangles", "error")]
    assert "no triangle" in problems[0].message
    with pytest.raises(bary.BaryError, match="no triangle"):
        bary.from_bytes(data)


def test_min_max_must_be_the_decoded_range() -> None:
    from microbake import dispc1, grid

    values = np.linspace(100, 1900, grid.vertex_count(5)).astype(np.uint16)
    block, decoded, _ = dispc1.encode_block(3, 5, values)
    exact = (int(decoded.min()), int(decoded.max()))
    assert bary.validate(dispc1_file(block, 5, 3, exact)) == []
    for loose in [(exact[0] - 1, exact[1]), (exact[0], exact[1] + 5), (0, 2047), (exact[0] + 1, exact[1])]:
        problems = bary.validate(dispc1_file(block, 5, 3, loose))
        assert [(p.code, p.severity, p.triangle) for p in problems] == [("minmax_decoded", "strict", 0)], loose
        assert f"[{loose[0]}, {loose[1]}]" in problems[0].message and f"[{exact[0]}, {exact[1]}]" in problems[0].message


def test_sublevel_blocks_with_bits_the_decoder_does_not_read_are_strict_problems() -> None:
    from microbake import dispc1, grid

    rng = np.random.default_rng(5)
    for fmt, level in [(2, 3), (3, 4), (3, 2), (1, 1)]:
        values = rng.integers(0, 2048, grid.vertex_count(level))
        block, decoded, _ = dispc1.encode_block(fmt, level, values)
        mm = (int(decoded.min()), int(decoded.max()))
        assert bary.validate(dispc1_file(block, level, fmt, mm)) == [], (fmt, level)
        # set one bit the level's decoding ignores: lvl5's own level-4 shift field (bit S+26) at
        # level 4 and below, lvl4's level-4 shift (S+46) below level 4, a lvl3 slot past the level
        bit = {2: 8 * 128 - 64 + 46, 3: 8 * 128 - 64 + 26, 1: 11 * grid.vertex_count(level)}[fmt]
        bad = bytearray(block)
        bad[bit // 8] |= 1 << (bit % 8)
        assert np.array_equal(dispc1.decode_triangle(fmt, level, bytes(bad)), decoded)  # the decoder ignores it
        problems = bary.validate(dispc1_file(bytes(bad), level, fmt, mm))
        assert [(p.code, p.severity, p.value) for p in problems] == [("sublevel_bits", "strict", bit)], (fmt, level)
        assert f"lvl{fmt + 2} block decoded at level {level}" in problems[0].message
    # the same bit in a block at its own level is a shift the decoder reads: not this problem
    block, decoded, _ = dispc1.encode_block(3, 5, rng.integers(0, 2048, grid.vertex_count(5)))
    assert "sublevel_bits" not in {p.code for p in bary.validate(dispc1_file(block, 5, 3, (0, 2047)))}
