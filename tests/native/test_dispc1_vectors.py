"""DispC1 against ../shared/vectors/dispc1: bit-exact decoding, byte-exact reference encoding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microbake import dispc1, grid

from .dispc1_vectors import read_blocks, read_mesh

ENC = ["enc_fmt1_L0", "enc_fmt1_L1", "enc_fmt1_L2", "enc_fmt1_L3", "enc_fmt2_L4", "enc_fmt3_L5"]
DEC = ["dec_random_fmt1_L3", "dec_random_fmt2_L4", "dec_random_fmt3_L5"]
# blocks decoded to a level below their format's (NVIDIA's sub-level rule, dispc1.md)
SUBLEVEL = [
    "dec_sublevel_fmt2_L2",
    "dec_sublevel_fmt2_L3",
    "dec_sublevel_fmt3_L2",
    "dec_sublevel_fmt3_L3",
    "dec_sublevel_fmt3_L4",
]
MESH = ["mesh_banded_smooth_default", "mesh_banded_detail_default", "mesh_L4_detail_nolosslessedges"]


def vdir(vectors: Path) -> Path:
    return vectors / "dispc1"


def test_every_vector_file_is_covered(vectors: Path) -> None:
    assert {p.stem for p in vdir(vectors).glob("*.bin")} == set(ENC + DEC + SUBLEVEL + MESH)


@pytest.mark.parametrize("name", ENC + DEC + SUBLEVEL)
def test_decoder_is_bit_exact(vectors: Path, name: str) -> None:
    f = read_blocks(vdir(vectors) / f"{name}.bin")
    assert f.records
    if name in SUBLEVEL:
        assert f.level < dispc1.block_level(f.format)
    umajor_to_bird = grid.umajor_to_bird_table(f.level)
    for k, r in enumerate(f.records):
        got = dispc1.decode_triangle(f.format, f.level, r.block, layout="umajor")
        assert np.array_equal(got, r.decoded), (name, k, r.tag)
        # the block decoder, bird order, agrees with the triangle decoder
        bird = dispc1.decode_block(f.format, r.block, f.level)
        assert np.array_equal(bird[umajor_to_bird], r.decoded), (name, k)


def test_random_blocks_include_every_tag(vectors: Path) -> None:
    for name in DEC + SUBLEVEL:
        tags = {r.tag for r in read_blocks(vdir(vectors) / f"{name}.bin").records}
        assert tags == {0, 1, 2, 3}, name


@pytest.mark.parametrize("name", ENC)
def test_reference_encoder_reproduces_nvidia_bytes(vectors: Path, name: str) -> None:
    f = read_blocks(vdir(vectors) / f"{name}.bin")
    for k, r in enumerate(f.records):
        assert r.input is not None
        data, decoded, sse = dispc1.encode_triangle(f.format, f.level, r.input, layout="umajor", strategy="reference")
        assert data == r.block, (name, k, r.tag)
        assert np.array_equal(decoded, r.decoded), (name, k)
        assert sse == int(((decoded.astype(np.int64) - r.input) ** 2).sum())


@pytest.mark.parametrize("name", ENC)
def test_optimized_encoder_never_worse_and_better_on_average(vectors: Path, name: str) -> None:
    f = read_blocks(vdir(vectors) / f"{name}.bin")
    total_ref = total_opt = 0
    for k, r in enumerate(f.records):
        assert r.input is not None
        _, _, sse_ref = dispc1.encode_triangle(f.format, f.level, r.input, layout="umajor", strategy="reference")
        data, decoded, sse_opt = dispc1.encode_triangle(f.format, f.level, r.input, layout="umajor")
        assert sse_opt <= sse_ref, (name, k)
        # what it reports is what it wrote
        assert np.array_equal(dispc1.decode_triangle(f.format, f.level, data, layout="umajor"), decoded)
        total_ref += sse_ref
        total_opt += sse_opt
    if f.format == 1:
        assert total_ref == total_opt == 0  # lvl3 is lossless
    else:
        assert total_opt < total_ref


def test_unused_bits_are_zero() -> None:
    rng = np.random.default_rng(7)
    reserved = {1: range(495, 512), 2: [1005, 1022, 1023], 3: [*range(882, 970), 1022, 1023]}
    for fmt, bits in reserved.items():
        level = fmt + 2
        for strategy in ("reference", "optimized"):
            for _ in range(20):
                values = rng.integers(0, 2048, grid.vertex_count(level))
                block, _, _ = dispc1.encode_block(fmt, level, values, strategy)  # type: ignore[arg-type]
                x = int.from_bytes(block, "little")
                assert all((x >> b) & 1 == 0 for b in bits), (fmt, strategy)
    # a lvl3 block of a level-1 triangle uses 6 of its 45 slots; the rest stays zero
    block, _, _ = dispc1.encode_block(1, 1, [2047] * 6)
    assert int.from_bytes(block, "little") >> 66 == 0


@pytest.mark.parametrize("name", MESH)
def test_mesh_vectors_decode(vectors: Path, name: str) -> None:
    m = read_mesh(vdir(vectors) / f"{name}.bin")
    values = dispc1.decompress_mesh(m.levels, m.compressed, m.byte_offsets, m.block_formats, layout="umajor")
    assert np.array_equal(values, m.decoded)
    for t in range(len(m.levels)):
        n = grid.vertex_count(int(m.levels[t]))
        tri = values[m.value_offsets[t] : m.value_offsets[t] + n]
        assert (tri.min(), tri.max()) == tuple(m.min_max[t])


@pytest.mark.parametrize("name", MESH)
def test_reference_mesh_mode_reproduces_nvidia_bytes(vectors: Path, name: str) -> None:
    m = read_mesh(vdir(vectors) / f"{name}.bin")
    assert m.format_bits == 0xFFFFFFFF
    out = dispc1.compress_mesh(
        m.indices,
        m.levels,
        m.values,
        value_offsets=m.value_offsets,
        layout="umajor",
        min_psnr=m.min_psnr,
        lossless_boundary="even" if m.lossless_edges else False,
        strategy="reference",
    )
    assert out.data == m.compressed
    assert np.array_equal(out.byte_offsets, m.byte_offsets)
    assert np.array_equal(out.block_formats, m.block_formats)
    assert np.array_equal(out.min_max, m.min_max)
    assert np.array_equal(out.decoded, m.decoded)
    assert out.edge_mismatches == 0 and out.gate_failures == 0
