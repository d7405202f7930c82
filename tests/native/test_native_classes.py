"""The binding's option and result classes, and the errors the native core raises: options
by name with the C++ defaults, results by name, failures as microbake.errors exceptions that
carry the native reason code."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from microbake import _native, bary, dispc1, dmm, errors, omm
from microbake.cancel import CancelToken

from .test_dispc1_mesh import mesh_values, quad_grid


def test_a_new_option_struct_holds_the_cpp_defaults() -> None:
    o = _native.OmmBakeOptions()
    assert (o.cutoff, o.compare, o.opaque_above, o.filter) == (
        0.5,
        _native.OmmCompare.Greater,
        True,
        _native.OmmFilter.Linear,
    )
    assert (o.address_u, o.address_v, o.border_alpha) == (_native.OmmAddress.Wrap, _native.OmmAddress.Wrap, 0.0)
    assert (o.format, o.promotion) == (_native.OmmFormat.FourState, _native.OmmPromotion.ForceOpaque)
    assert (o.special_indices, o.dedup, o.threads) == (True, True, 1)
    d = _native.DispC1CompressOptions()
    assert (d.min_psnr, d.max_error, d.formats, d.lossless_boundary, d.threads) == (50.0, -1, 0, 0, 1)
    assert d.strategy == _native.DispC1Strategy.Optimized


def test_option_fields_are_typed() -> None:
    o = _native.OmmBakeOptions()
    with pytest.raises(TypeError):
        o.format = _native.OmmPromotion.ForceOpaque  # type: ignore[assignment]
    with pytest.raises(TypeError):
        o.promotion = _native.OmmFormat.TwoState  # type: ignore[assignment]
    with pytest.raises(TypeError):
        o.address_u = "clamp"  # type: ignore[assignment]
    o.address_v = _native.OmmAddress.Clamp
    assert (o.address_u, o.address_v) == (_native.OmmAddress.Wrap, _native.OmmAddress.Clamp)


def test_dispc1_python_defaults_are_the_native_ones() -> None:
    p = inspect.signature(dispc1.compress_mesh).parameters
    d = _native.DispC1CompressOptions()
    assert p["min_psnr"].default == d.min_psnr
    assert (p["max_error"].default is None) == (d.max_error < 0)
    assert dispc1.parse_formats(p["formats"].default) == 0b1110 and d.formats == 0  # 0: all three
    assert bool(p["lossless_boundary"].default) == bool(d.lossless_boundary)
    assert p["threads"].default == d.threads
    assert dispc1._STRATEGIES[p["strategy"].default] == d.strategy
    q = inspect.signature(dmm.compress_bary).parameters
    assert all(q[n].default == p[n].default for n in ("min_psnr", "max_error", "formats", "lossless_boundary"))


def test_results_are_named() -> None:
    uvs = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    alpha = np.ones((4, 4), np.float32)
    r = _native.omm_bake(
        np.arange(3, dtype=np.uint32),
        uvs.reshape(-1),
        np.zeros(1, np.uint8),
        [alpha],
        _native.OmmBakeOptions(),
        None,
        None,
    )
    assert isinstance(r, _native.OmmBake)
    assert r.states == (0, 1, 0, 0) and r.omm_count == 0 and r.indices.tolist() == [-2]
    assert r.bakes == 1 and r.nonfinite_triangles == 0 and r.array == b"" and r.descriptors == b""
    with pytest.raises(AttributeError):
        r.bakes = 2  # type: ignore[misc]
    e = _native.dispc1_encode_block(1, 3, np.zeros(45, np.uint16), _native.DispC1Strategy.Optimized)
    assert isinstance(e, _native.DispC1Encoded) and len(e.data) == 64 and e.sse == 0 and e.decoded.tolist() == [0] * 45


def test_bake_failure_carries_the_code() -> None:
    uvs = np.zeros(6, np.float32)
    with pytest.raises(errors.InputError, match="outside the UV array") as e:
        _native.omm_bake(
            np.array([0, 1, 7], np.uint32), uvs, np.zeros(1, np.uint8), [np.ones((2, 2), np.float32)],
            _native.OmmBakeOptions(), None, None,
        )  # fmt: skip
    assert e.value.code == _native.OmmBakeStatus.BadIndex and e.value.code.name == "BadIndex"


def test_level_jump_carries_the_code() -> None:
    indices = quad_grid(2, 1, np.random.default_rng(0), rotate=False)
    levels = np.array([1, 3, 3, 3])
    values = mesh_values(indices, levels, 2, np.random.default_rng(0), "smooth")
    with pytest.raises(dispc1.DispC1Error, match=r"\(0, 1\)") as e:
        dispc1.compress_mesh(indices, levels, values)
    assert e.value.code == _native.DispC1MeshStatus.LevelJump


def test_cancel_carries_the_code() -> None:
    rng = np.random.default_rng(4)
    indices = quad_grid(2, 2, rng, rotate=False)
    levels = np.full(len(indices), 3)
    values = mesh_values(indices, levels, 2, rng, "noise")
    token = CancelToken()
    token.cancel()
    with pytest.raises(errors.Canceled) as e:
        dispc1.compress_mesh(indices, levels, values, cancel=token)
    assert e.value.code == _native.DispC1MeshStatus.Canceled
    uvs = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    with pytest.raises(errors.Canceled) as f:
        omm.bake(np.arange(3).reshape(1, 3), uvs, np.eye(8, dtype=np.float32), level=6, cancel=token)
    assert f.value.code == _native.OmmBakeStatus.Canceled


def test_serializer_failure_carries_the_code() -> None:
    values = (bary.STD_IDS["Values"], np.zeros(16, np.uint8), 4, np.zeros(0, np.uint8))
    with pytest.raises(errors.InputError, match="given twice") as e:
        _native.bary_serialize([values, values])
    assert e.value.code == _native.BaryWriteStatus.DuplicateStandard


def test_python_errors_have_no_code() -> None:
    with pytest.raises(omm.OmmError) as e:
        omm.bake(np.arange(3).reshape(1, 3), np.zeros((3, 2)), np.ones((2, 2)), level=13)
    assert e.value.code is None
    assert errors.LimitExceeded("big", "max_pixels", 4).code is None
