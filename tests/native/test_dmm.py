"""microbake.dmm: uncompressed displacement .bary <-> DispC1 .bary."""

from __future__ import annotations

import numpy as np
import pytest

from microbake import bary, dispc1, dmm, grid

from ..dmm_fixtures import displacement_bary

F = bary.Format


@pytest.mark.parametrize("fmt", [F.R11_UNORM_PACK16, F.R16_UNORM, F.R8_UNORM, F.R32_SFLOAT])
@pytest.mark.parametrize("layout", ["bird", "umajor"])
def test_compress_is_valid_strict_and_round_trips(fmt: int, layout: str) -> None:
    data, _ = displacement_bary(fmt=fmt, layout=layout, bias=0.25, scale=2.0 if fmt == F.R32_SFLOAT else 1.0)
    assert bary.validate(data) == []
    out, stats = dmm.compress_bary(data, min_psnr=50)
    assert bary.validate(out) == [], [str(p) for p in bary.validate(out)]
    f = bary.from_bytes(out, strict=True)
    assert f.values_info is not None and f.values_info.format == F.DISPC1_R11_UNORM_BLOCK
    assert f.values_info.byte_alignment == 128
    assert f.has("MeshTriangleIndices") and f.has("HistogramEntries") and f.has("GroupHistograms")
    assert stats["psnr"] is None or stats["psnr"] >= 50
    back = bary.from_bytes(dmm.decompress_bary(out, layout=layout), strict=True)  # type: ignore[arg-type]
    assert back.values is not None and back.values_info is not None
    assert back.values_info.layout == (1 if layout == "umajor" else 2)
    mm = back.triangle_min_maxs
    assert mm is not None and f.triangle_min_maxs is not None
    assert np.array_equal(mm, f.triangle_min_maxs)  # min/max of the decoded values
    assert back.triangles is not None
    # the decoded values are the compressed file's content, decoded
    tris = f.triangles
    assert tris is not None
    first = dispc1.decode_triangle(int(tris["block_format"][0]), int(tris["subdiv_level"][0]), bytes(f.values), layout)  # type: ignore[arg-type]
    assert np.array_equal(back.values[: len(first)], first)


def test_unorm_inputs_keep_group_bias_and_scale() -> None:
    data, _ = displacement_bary(fmt=F.R16_UNORM, bias=0.5, scale=3.0)
    out, _ = dmm.compress_bary(data)
    g = bary.from_bytes(out).groups
    assert g is not None and g["float_bias"][0][0] == 0.5 and g["float_scale"][0][0] == 3.0


def test_float_input_is_quantised_with_rounding() -> None:
    data, _ = displacement_bary(fmt=F.R32_SFLOAT, level=3, bias=0.0, scale=1.0)
    src = bary.from_bytes(data)
    assert src.values is not None
    real = src.values.astype(np.float64)
    out, _ = dmm.compress_bary(data, max_error=0)  # lossless: the file holds the quantised input
    f = bary.from_bytes(out)
    g = f.groups
    assert g is not None
    lo, span = float(g["float_bias"][0][0]), float(g["float_scale"][0][0])
    assert lo == pytest.approx(real.min(), abs=1e-6) and span == pytest.approx(real.max() - real.min(), abs=1e-6)
    back = bary.from_bytes(dmm.decompress_bary(out))
    assert back.values is not None
    expected = np.rint((real - lo) / span * 2047)  # rounding, not truncation
    assert np.array_equal(back.values.astype(np.int64), expected.astype(np.int64))
    assert np.abs(back.values / 2047 * span + lo - real).max() <= span / 2047 / 2 + 1e-6


def test_mesh_argument_and_errors() -> None:
    data, indices = displacement_bary(with_indices=False, level=3)
    with pytest.raises(dmm.DmmError, match="--mesh"):
        dmm.compress_bary(data)
    out, _ = dmm.compress_bary(data, mesh=indices)
    assert bary.validate(out) == []
    with pytest.raises(dmm.DmmError, match="already DispC1"):
        dmm.compress_bary(out)
    with pytest.raises(dmm.DmmError, match="not a DispC1"):
        dmm.decompress_bary(data)
    with pytest.raises(dmm.DmmError, match=r"invalid \.bary"):
        dmm.compress_bary(data[:100])
    levels = np.full(len(indices), 3)
    levels[0] = 5
    jumpy, _ = displacement_bary(level=3, levels=levels)
    with pytest.raises(dmm.DmmError, match=r"more than one subdivision level: \(0, 1\)"):
        dmm.compress_bary(jumpy)


def test_mixed_levels_and_formats() -> None:
    band = [3, 4, 5, 4]  # per quad column: neighbours differ by at most one level
    levels = np.array([band[i] for _ in range(4) for i in range(4) for _ in range(2)])
    data, _ = displacement_bary(level=4, levels=levels, kind="noise")
    out, stats = dmm.compress_bary(data, min_psnr=45)
    assert bary.validate(out) == []
    assert stats["edge_mismatches"] == 0
    used = {(h["subdiv_level"], h["block_format"]) for h in stats["histogram"]}
    assert (3, 1) in used and any(lv == 5 for lv, _ in used)


@pytest.mark.parametrize("layout", ["bird", "umajor"])
def test_packed_mips_hold_the_decoded_level2_vertices(layout: str) -> None:
    band = [3, 4, 5, 4]  # levels 3 (no mip), 4 and 5 (a mip each)
    levels = np.array([band[i] for _ in range(4) for i in range(4) for _ in range(2)])
    data, _ = displacement_bary(level=4, levels=levels, layout=layout, kind="detail")
    out, stats = dmm.compress_bary(data, mips=True)
    assert bary.validate(out) == [], [str(p) for p in bary.validate(out)]
    plain, _ = dmm.compress_bary(data)
    f, g = bary.from_bytes(out, strict=True), bary.from_bytes(plain)
    assert f.values is not None and g.values is not None and bytes(f.values) == bytes(g.values)  # mips only add
    tri_mips, group_mips = f.array("TriangleUncompressedMips"), f.array("GroupUncompressedMips")
    info, mips = f.element_info("UncompressedMips"), f.array("UncompressedMips")
    assert info is not None and info.format == F.R11_UNORM_PACKED_ALIGN32 and info.byte_size == 1
    assert len(tri_mips) == len(levels) and len(group_mips) == 1
    assert stats["mip_bytes"] == len(mips) == 24 * int((levels >= 4).sum()) == group_mips["mip_count"][0]
    # decode every triangle independently of dmm (one decode_triangle each, bird order) and
    # pick its level-2 vertices by their (u, v)
    tris = f.triangles
    assert tris is not None
    for t, level in enumerate(levels.tolist()):
        off, lv2 = int(tri_mips["mip_offset"][t]), int(tri_mips["subdiv_level"][t])
        if level < 4:
            assert off == 0xFFFFFFFF and lv2 == 0
            continue
        assert lv2 == 2 and off % 4 == 0
        fmt, start = int(tris["block_format"][t]), int(tris["values_offset"][t])
        decoded = dispc1.decode_triangle(fmt, level, bytes(f.values[start:]), "bird")
        step = 1 << (level - 2)
        want = [decoded[grid.bird_vertex_index(u * step, v * step, level)] for u, v in grid.bird_vertices_table(2)]
        assert np.array_equal(dmm.unpack_r11(bytes(mips[off : off + 24]), 15), want)


def test_pack_r11_round_trips_and_is_lsb_first() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 15, 45, 100):
        v = rng.integers(0, 2048, n).astype(np.uint16)
        packed = dmm.pack_r11(v)
        assert len(packed) == (n * 11 + 31) // 32 * 4
        assert np.array_equal(dmm.unpack_r11(packed, n), v)
    # value 0 in bits 0..10, value 1 in bits 11..21, value 2 straddles words 0 and 1
    word0, word1 = np.frombuffer(dmm.pack_r11([0x7FF, 0, 0x7FF]), "<u4")
    assert word0 == 0x7FF | (0x3FF << 22) and word1 == 0x1


def test_validator_checks_the_mips() -> None:
    data, _ = displacement_bary(level=4)
    out, _ = dmm.compress_bary(data, mips=True)
    f = bary.from_bytes(out)
    assert f.groups is not None and f.triangles is not None and f.values_info is not None

    def rebuild(tri_mips: np.ndarray, group_mips: np.ndarray, fmt: int = F.R11_UNORM_PACKED_ALIGN32) -> list[str]:
        image = bary.build(
            values=f.values,
            value_format=F.DISPC1_R11_UNORM_BLOCK,
            value_layout=bary.ValueLayout.BIRD_CURVE,
            value_frequency=bary.ValueFrequency.PER_VERTEX,
            groups=f.groups,
            triangles=f.triangles,
            min_maxs=f.triangle_min_maxs,
            histogram_entries=f.array("HistogramEntries"),
            group_histograms=f.array("GroupHistograms"),
            mesh={"UncompressedMips": (fmt, f.array("UncompressedMips"))},
            arrays={"TriangleUncompressedMips": tri_mips, "GroupUncompressedMips": group_mips},
        )
        return [p.code for p in bary.validate(image)]

    tri_mips = f.array("TriangleUncompressedMips").copy()
    group_mips = f.array("GroupUncompressedMips").copy()
    assert rebuild(tri_mips, group_mips) == []
    bad = tri_mips.copy()
    bad["mip_offset"][1] = 2  # unaligned and overlapping triangle 0's
    assert "mips_range" in rebuild(bad, group_mips)
    bad = tri_mips.copy()
    bad["subdiv_level"][0] = 4  # not below the triangle's level
    codes = rebuild(bad, group_mips)
    assert "mips_level" in codes and "mips_range" in codes  # a level-4 mip does not fit either
    short = group_mips.copy()
    short["mip_count"][0] -= 4  # the last triangle's mip runs past its group's
    assert rebuild(tri_mips, short) == ["mips_range"]
    past = group_mips.copy()
    past["mip_first"][0] = 8  # the group runs past the data
    assert "mips_range" in rebuild(tri_mips, past)
    assert "mips_element_format" in rebuild(tri_mips, group_mips, fmt=F.R8_UINT)
    problems = bary.validate(out)
    assert problems == []
    bad = tri_mips.copy()
    bad["subdiv_level"][3] = 7
    msgs = [str(p) for p in bary.validate(out.replace(tri_mips.tobytes(), bad.tobytes()))]
    assert any("triangle 3: mip level 7 is not below" in m for m in msgs), msgs
