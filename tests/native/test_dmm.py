"""microbake.dmm: uncompressed displacement .bary <-> DispC1 .bary."""

from __future__ import annotations

import numpy as np
import pytest

from microbake import bary, dispc1, dmm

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
