"""The .bary and API-ready outputs of a bake: valid, complete, and decoding to the same states."""

from __future__ import annotations

import numpy as np
import pytest

from microbake import bary, omm

from .omm_vectors import load_case


@pytest.fixture(scope="module")
def leaves():
    c = load_case("GlassVaseFlowers")
    return c, omm.bake(c.indices, c.uvs, c.alpha, level=5), omm.bake(c.indices, c.uvs, c.alpha, level=3, format=2)


def test_bary_is_valid_and_round_trips(leaves):
    c, four, two = leaves
    data = omm.to_bary([four, two])
    assert bary.validate(data) == []  # strict included
    f = bary.from_bytes(data, strict=True)
    groups, tris = f.groups, f.triangles
    assert len(groups) == 2 and groups[0]["triangle_count"] == four.omm_count
    assert groups[1]["triangle_first"] == four.omm_count
    mapping = f.array("MeshTriangleMappings")
    assert mapping.dtype == np.int16 and len(mapping) == 2 * len(c.indices)
    values = f.values.tobytes()
    for gi, (g, b) in enumerate(zip(groups, (four, two), strict=True)):
        for t in range(0, len(c.indices), 97):
            m = int(mapping[gi * len(c.indices) + t])
            if m < 0:
                assert np.all(b.states(t) == -m - 1)
                continue
            rec = tris[int(g["triangle_first"]) + m]
            got = omm.decode_block(values, int(g["value_first"]) + int(rec["values_offset"]), int(rec["subdiv_level"]),
                                   int(rec["block_format"]))  # fmt: skip
            assert np.array_equal(got, b.states(t))
    hist = f.histogram_entries
    assert int(hist["count"][: f.group_histograms[0]["entry_count"]].sum()) == four.omm_count


def test_api_outputs(leaves):
    c, four, two = leaves
    d = four.descriptors
    sizes = np.array([omm.block_bytes(int(r["format"]), int(r["subdivision_level"])) for r in d])
    assert np.all(d["offset"] % sizes == 0)  # larger blocks first: every offset a multiple of its size
    assert int(d["offset"][-1]) + int(sizes[-1]) == len(four.array)
    assert four.index_format == 16 and len(four.index_buffer()) == 2 * len(c.indices)
    assert int(four.array_usage()["count"].sum()) == four.omm_count
    assert int(four.index_usage()["count"].sum()) == int((four.indices >= 0).sum())
    assert four.array_usage().itemsize == 12 and d.itemsize == 8
    s = four.stats()
    assert s["omm_count"] == four.omm_count and 0.98 < s["known_coverage"] <= 1
    assert abs(sum(s["fractions"].values()) - 1) < 1e-9
    assert two.block_format == 1 and set(np.unique(two.states(0))) <= {0, 1}


def test_identical_blocks_share_an_omm(leaves):
    c, four, _ = leaves
    undeduped = omm.bake(c.indices, c.uvs, c.alpha, level=5, dedup=False)
    assert undeduped.omm_count > four.omm_count
    for t in range(0, len(c.indices), 41):
        assert np.array_equal(undeduped.states(t), four.states(t))


def test_budget_lowers_levels_and_refuses_too_small(leaves):
    c, four, _ = leaves
    small = omm.bake(c.indices, c.uvs, c.alpha, level=5, max_array_bytes=len(four.array) // 3)
    assert len(small.array) <= len(four.array) // 3 and int(small.levels.max()) < 5
    with pytest.raises(omm.OmmError, match="array budget too small"):
        omm.bake(c.indices, c.uvs, c.alpha, level=5, max_array_bytes=1, special_indices=False)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"level": 13}, "0..12"),
        ({"format": 3}, "format"),
        ({"address": "tile"}, "address"),
        ({"filter": "cubic"}, "filter"),
    ],
)
def test_bad_options(kwargs, message):
    uvs = np.zeros((3, 2), np.float32)
    with pytest.raises(omm.OmmError, match=message):
        omm.bake(np.arange(3).reshape(1, 3), uvs, np.ones((2, 2)), **kwargs)


def test_bad_mesh():
    with pytest.raises(omm.OmmError, match="no texture coordinates"):
        omm.bake(np.arange(3).reshape(1, 3), np.zeros((0, 2)), np.ones((2, 2)))
    with pytest.raises(omm.OmmError, match="outside"):
        omm.bake(np.array([[0, 1, 5]]), np.zeros((3, 2)), np.ones((2, 2)))


def test_auto_levels_follow_texel_density():
    uvs = np.array([[0, 0], [1, 0], [0, 1], [0, 0], [0.01, 0], [0, 0.01]], np.float32)
    lv = omm.auto_levels(np.arange(6).reshape(2, 3), uvs, 1024, 1024, texels_per_microtri=2, max_level=12)
    # 524288 texels / 2 -> 4^9 = 262144; 52.4 texels / 2 -> 4^3 = 64 >= 26.2
    assert lv.tolist() == [9, 3]
    assert omm.auto_levels(np.arange(6).reshape(2, 3), uvs, 1024, 1024, max_level=4).tolist() == [4, 3]


def test_progress_reports_the_bakers_counters():
    c = load_case("synth10k")
    seen: list[tuple[int, int]] = []
    b = omm.bake(c.indices, c.uvs, c.alpha, level=7, threads=2, progress=lambda d, t: seen.append((d, t)))
    assert seen, seen  # at least at the end (how often while it runs depends on the machine)
    total = seen[-1][1]
    assert total == b.bakes * 4**7 and seen[-1][0] == total
    # nothing before the total is known (it was (0, 0) on a loaded machine), never backwards
    assert all(0 <= d <= t == total for d, t in seen) and [d for d, _ in seen] == sorted(d for d, _ in seen)
    plain = omm.bake(c.indices, c.uvs, c.alpha, level=7, threads=2)
    assert plain.array == b.array


def test_cancel_stops_the_bake():
    import threading

    from microbake.cancel import CancelToken
    from microbake.errors import Canceled

    c = load_case("synth10k")
    token = CancelToken()
    token.cancel()
    with pytest.raises(Canceled):
        omm.bake(c.indices, c.uvs, c.alpha, level=7, threads=2, cancel=token)

    # an exception from the progress callback cancels the native bake, which is joined first
    class Stop(Exception):
        pass

    def stop(done: int, total: int) -> None:
        raise Stop()

    with pytest.raises(Stop):
        omm.bake(c.indices, c.uvs, c.alpha, level=9, threads=2, progress=stop)
    assert not [t for t in threading.enumerate() if t.name == "omm-bake"]


def test_a_bary_of_special_indices_only_is_refused():
    uvs = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    b = omm.bake(np.arange(3).reshape(1, 3), uvs, np.ones((8, 8), np.float32), level=3)
    assert b.omm_count == 0 and b.indices.tolist() == [-2]
    with pytest.raises(omm.OmmError, match="nothing to store: every triangle is uniform"):
        omm.to_bary([b])
    # with one block to store it is written (the uniform bake is a group of special indices)
    some = omm.bake(np.arange(3).reshape(1, 3), uvs, np.ones((8, 8), np.float32), level=3, special_indices=False)
    assert not bary.validate(omm.to_bary([b, some]))
