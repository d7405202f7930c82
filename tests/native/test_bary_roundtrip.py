"""write -> read -> write round trips of random, valid .bary content (hypothesis)."""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from microbake import bary, dispc1, grid

F = bary.Format


def min_max(kind: str, values: np.ndarray, group: tuple[Any, ...], tri: tuple[int, int, int]) -> tuple[int, int]:
    offset, level, fmt = tri
    if kind == "dispc1":
        tv = dispc1.decode_triangle(fmt, level, values[group[2] + offset :].tobytes())
    else:
        tv = values[group[2] + offset : group[2] + offset + grid.vertex_count(level)]
    return int(tv.min()), int(tv.max())


@st.composite
def displacement_files(draw: st.DrawFn) -> dict[str, Any]:
    """Uncompressed R11/R8/R16/R32f or DispC1-shaped content in 1..3 groups."""
    kind = draw(st.sampled_from(["r11", "r8", "r16", "r32f", "dispc1", "opac1"]))
    group_count = draw(st.integers(1, 3))
    groups, tris, hist, ghist, values = [], [], [], [], []
    value_total = 0
    for _ in range(group_count):
        levels = draw(st.lists(st.integers(0, 3), min_size=1, max_size=5))
        lo, hi = min(levels), max(levels)
        offsets, blocks = [], []
        offset = 0
        for lv in levels:
            if kind == "dispc1":
                bf = draw(st.integers(1, 3))
                size = (1 << (2 * max(0, lv - (bf + 2)))) * (64 if bf == 1 else 128)
            elif kind == "opac1":
                bf = draw(st.integers(1, 2))
                size = -(-grid.triangle_count(lv) // (8 if bf == 1 else 4))
            else:
                bf, size = 0, grid.vertex_count(lv)
            if kind == "dispc1" and bf > 1:
                offset = -(-offset // 128) * 128  # 128-byte blocks start at multiples of 128
            offsets.append(offset)
            blocks.append(bf)
            offset += size
        counts: dict[tuple[int, int], int] = {}
        for lv, bf in zip(levels, blocks, strict=True):
            counts[(lv, bf)] = counts.get((lv, bf), 0) + 1
        ghist.append((len(hist), len(counts)))
        hist += [(c, lv, bf) for (lv, bf), c in sorted(counts.items())]
        groups.append((len(tris), len(levels), value_total, offset, lo, hi, (0.0,) * 4, (1.0,) * 4))
        tris += [(o, lv, bf) for o, lv, bf in zip(offsets, levels, blocks, strict=True)]
        value_total += offset
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    fmt, freq = {
        "r11": (F.R11_UNORM_PACK16, 1),
        "r8": (F.R8_UNORM, 1),
        "r16": (F.R16_UNORM, 1),
        "r32f": (F.R32_SFLOAT, 1),
        "dispc1": (F.DISPC1_R11_UNORM_BLOCK, 1),
        "opac1": (F.OPAC1_RX_UINT_BLOCK, 2),
    }[kind]
    if kind == "r11":
        values = rng.integers(0, 2048, value_total, dtype=np.uint16)
    elif kind == "r32f":
        values = rng.random(value_total, dtype=np.float32)
    elif kind == "r16":
        values = rng.integers(0, 65536, value_total, dtype=np.uint16)
    elif kind == "dispc1":  # real blocks of random values: zeros where the decoder reads nothing
        values = np.zeros(value_total, dtype=np.uint8)
        for g in groups:
            for o, lv, bf in tris[g[0] : g[0] + g[1]]:
                block, _, _ = dispc1.encode_triangle(bf, lv, rng.integers(0, 2048, grid.vertex_count(lv)))
                values[g[2] + o : g[2] + o + len(block)] = np.frombuffer(block, np.uint8)
    else:
        values = rng.integers(0, 256, value_total, dtype=np.uint8)
    args: dict[str, Any] = dict(
        values=values, value_format=fmt, value_layout=2, value_frequency=freq, groups=groups, triangles=tris
    )
    if kind in ("dispc1", "opac1") or draw(st.booleans()):
        args["histogram_entries"], args["group_histograms"] = hist, ghist
    if draw(st.booleans()) and kind not in ("opac1",):
        if kind in ("r11", "dispc1"):  # checked against the (decoded) values
            mm = np.array([min_max(kind, values, g, t) for g in groups for t in tris[g[0] : g[0] + g[1]]])
            args["min_maxs"] = mm.reshape(-1, 2)
        else:
            mm = rng.integers(0, 256 if kind == "r8" else 2048, (len(tris), 2))
            mm.sort(axis=1)
            args["min_maxs"] = mm.astype(values.dtype)
    if draw(st.booleans()):
        args["extra"] = [((1, 2, 3, draw(st.integers(0, 9))), draw(st.binary(max_size=9)))]
    return args


@given(displacement_files())
@settings(max_examples=300, deadline=None)
def test_build_read_build(args: dict[str, Any]) -> None:
    data = bary.build(**args)
    assert bary.validate(data) == []
    f = bary.from_bytes(data, strict=True)
    assert f.to_bytes() == data
    # the arrays we put in come back out
    assert f.values is not None and f.triangles is not None
    assert np.array_equal(f.values.reshape(-1), np.asarray(args["values"]).reshape(-1))
    assert [tuple(t) for t in f.triangles.tolist()] == [tuple(t) for t in args["triangles"]]
    assert f.size == len(data)
    # building again from what was read gives the same bytes
    again = bary.build(
        values=f.values,
        value_format=args["value_format"],
        value_layout=2,
        value_frequency=args["value_frequency"],
        groups=f.groups,
        triangles=f.triangles,
        min_maxs=f.triangle_min_maxs,
        histogram_entries=f.histogram_entries,
        group_histograms=f.group_histograms,
        extra=[(p.id, bytes(p.payload)) for p in f.properties if p.name is None],
    )
    assert again == data


@given(displacement_files(), st.randoms(use_true_random=False))
@settings(max_examples=100, deadline=None)
def test_property_order_of_input_does_not_matter(args: dict[str, Any], rnd: Any) -> None:
    data = bary.build(**args)
    f = bary.from_bytes(data)
    shuffled = list(f.properties)
    rnd.shuffle(shuffled)
    from microbake.bary import _serialize  # the serializer behind BaryFile.to_bytes

    unknown_order = [p for p in f.properties if p.name is None]
    reordered = [p for p in shuffled if p.name] + unknown_order
    assert _serialize(reordered) == data


def test_padding_is_zero_and_offsets_aligned() -> None:
    data = bary.build(
        values=np.zeros(128, np.uint8),
        value_format=F.DISPC1_R11_UNORM_BLOCK,
        value_layout=2,
        value_frequency=1,
        groups=[(0, 1, 0, 128, 4, 4, (0,) * 4, (1,) * 4)],
        triangles=[(0, 4, 2)],
        histogram_entries=[(1, 4, 2)],
        group_histograms=[(0, 1)],
        min_maxs=[(0, 0)],
    )
    assert bary.validate(data) == []
    f = bary.from_bytes(data)
    p = f.get("Values")
    assert p is not None and p.alignment == 128
    # The DispC1 payload starts 128 bytes into the property, the bytes between are zero.
    table = {q.name: q for q in f.properties}
    values_start = data.index(table["Values"].info)
    assert data[values_start + 24 : values_start + 128] == bytes(104)


def test_duplicate_standard_property_is_refused() -> None:
    f = bary.from_bytes(
        bary.build(
            values=np.zeros(3, np.uint16),
            value_format=F.R11_UNORM_PACK16,
            value_layout=2,
            value_frequency=1,
            groups=[(0, 1, 0, 3, 0, 0, (0,) * 4, (1,) * 4)],
            triangles=[(0, 0, 0)],
        )
    )
    import pytest

    from microbake.bary import _serialize

    with pytest.raises(ValueError, match="twice"):
        _serialize([*f.properties, f.properties[0]])
