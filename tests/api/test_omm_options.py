"""The OMM option set is spelled once (api/models.py OmmParams; the defaults of the bake
options are omm::BakeOptions' initialisers), and each option reaches the native struct by
its name along every path: CLI -> model -> bake_asset -> omm.bake -> native, and job params
-> model -> pipeline -> native. Swapping address_u / address_v, or format / promotion,
anywhere on the way changes the states these tests read."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

from microbake import _native, bary, images, omm, omm_assets
from microbake.api.cli._omm import bake_cmd
from microbake.api.models import DmmParams, OmmParams, normalise_params
from microbake.worker.pipeline import run_pipeline

from .test_cli import run

TR, OP = 0, 1
# Alpha (row = v, column = u, nearest): opaque only in texel (0, 0).
ALPHA = np.array([[255, 0], [0, 0]], np.uint8)
# UV triangles (glTF convention, v = 0 at the top row), each inside one texel cell:
UV_TRIANGLES = [
    [(1.1, 0.1), (1.4, 0.1), (1.1, 0.4)],  # A: u past the edge: clamp -> texel (1, 0) T, wrap -> (0, 0) O
    [(0.1, 1.1), (0.4, 1.1), (0.1, 1.4)],  # B: v past the edge: clamp -> texel (0, 1) T, wrap -> (0, 0) O
    [(0.1, 0.1), (0.9, 0.1), (0.1, 0.4)],  # C: over both texels of row 0: mixed (unknown)
]


def _obj(tmp_path: Path) -> tuple[Path, Path]:
    """The triangles as an OBJ (v flipped: OBJ's v = 0 is the bottom row) and the texture."""
    lines = []
    for tri in UV_TRIANGLES:
        lines += [f"v {u} {v} 0" for u, v in tri]
        lines += [f"vt {u} {1 - v}" for u, v in tri]
    lines += [f"f {3 * k + 1}/{3 * k + 1} {3 * k + 2}/{3 * k + 2} {3 * k + 3}/{3 * k + 3}" for k in range(3)]
    mesh = tmp_path / "m.obj"
    mesh.write_text("\n".join(lines) + "\n")
    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[..., 3] = ALPHA
    texture = tmp_path / "t.png"
    images.save_png(texture, rgba)
    return mesh, texture


def _level0_states(bary_bytes: bytes) -> list[int]:
    """Per mesh triangle, its one state at level 0 (special indices expanded)."""
    f = bary.from_bytes(bary_bytes)
    mapping = np.asarray(f.array("MeshTriangleMappings")).reshape(-1)
    assert f.groups is not None and f.triangles is not None and f.values is not None
    first = int(f.groups[0]["value_first"])
    values = np.asarray(f.values, np.uint8).reshape(-1)
    out = []
    for idx in mapping.tolist():
        if idx < 0:
            out.append(-idx - 1)
            continue
        tri = f.triangles[idx]
        byte = int(values[first + int(tri["values_offset"])])
        out.append(byte & (1 if int(tri["block_format"]) == 1 else 3))
    return out


# (params, states of A, B, C): address u,v and format / promotion, asymmetric on purpose
CASES = [
    ({"address": "clamp,wrap", "format": 2, "promotion": "force-transparent"}, [TR, OP, TR]),
    ({"address": "wrap,clamp", "format": 2, "promotion": "force-opaque"}, [OP, TR, OP]),
    ({"address": "clamp,wrap", "format": 4, "promotion": "force-transparent"}, [TR, OP, "unknown"]),
]


def _check(states: list[int], expected: list[object]) -> None:
    assert states[:2] == expected[:2]
    if expected[2] == "unknown":
        assert states[2] in (2, 3)
    else:
        assert states[2] == expected[2]


@pytest.mark.parametrize(("params", "expected"), CASES)
def test_library_by_name(tmp_path: Path, params: dict[str, object], expected: list[object]) -> None:
    mesh, texture = _obj(tmp_path)
    asset = omm_assets.bake_asset(mesh, texture=texture, level=0, filter="nearest", special_indices=False, **params)
    _check(_level0_states(asset.to_bary()), expected)
    u, v = str(params["address"]).split(",")
    opts = omm.native_options(**params)
    modes = omm.VOCABULARY[_native.OmmAddress]
    assert (opts.address_u, opts.address_v) == (modes[u], modes[v])
    formats, promotions = omm.VOCABULARY[_native.OmmFormat], omm.VOCABULARY[_native.OmmPromotion]
    assert (opts.format, opts.promotion) == (formats[params["format"]], promotions[params["promotion"]])


@pytest.mark.parametrize(("params", "expected"), CASES)
def test_cli_by_name(tmp_path: Path, params: dict[str, object], expected: list[object]) -> None:
    mesh, texture = _obj(tmp_path)
    out = tmp_path / "out.bary"
    args = [f"--{k.replace('_', '-')}={v}" for k, v in params.items()]
    r = run("omm", "bake", str(mesh), "--texture", str(texture), "--level", "0", "--filter", "nearest",
            "--no-special-indices", *args, "-o", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    _check(_level0_states(out.read_bytes()), expected)


@pytest.mark.parametrize(("params", "expected"), CASES)
def test_job_params_by_name(tmp_path: Path, params: dict[str, object], expected: list[object]) -> None:
    mesh, texture = _obj(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    job = normalise_params("omm", {"level": 0, "filter": "nearest", "special_indices": False, **params})
    result = run_pipeline(
        "omm", {"mesh": mesh, "texture": texture}, {"mesh": "m.obj", "texture": "t.png"}, job, work, lambda p, s: None
    )
    out = {o.name: o for o in result.outputs}
    _check(_level0_states(out["m.bary"].data), expected)


def test_special_indices_carry_the_same_states(tmp_path: Path) -> None:
    mesh, texture = _obj(tmp_path)
    assert images.load_alpha(texture).alpha_u8.tolist() == ALPHA.tolist()  # the fixture's texels
    asset = omm_assets.bake_asset(mesh, texture=texture, level=0, filter="nearest", address="clamp,wrap", format=2)
    assert asset.primitives[0].bake.indices.tolist() == [-1 - TR, -1 - OP, -1 - OP]  # C: force-opaque, the default


def test_model_defaults_are_the_native_initialisers() -> None:
    native = _native.OmmBakeOptions()
    defaults = OmmParams()
    for name in omm.OPTIONS:
        table = omm.VOCABULARY.get(type(getattr(native, name)))
        value = getattr(native, name)
        assert omm.DEFAULTS[name] == (value if table is None else next(k for k, v in table.items() if v == value))
        if name in OmmParams.model_fields and OmmParams.model_fields[name].default is not None:
            assert getattr(defaults, name) == omm.DEFAULTS[name], name
    # no bake option of the model is missing from the native struct (or spelled otherwise)
    asset_level = set(inspect.signature(omm_assets.bake_asset).parameters) - {"mesh", "options"}
    assert set(OmmParams.model_fields) - asset_level <= {*omm.OPTIONS, "address"}


def test_model_names_are_the_native_ones() -> None:
    # the API process imports no native code: the model spells these, the native side decides
    from microbake import dispc1
    from microbake.api import models

    assert tuple(omm.ADDRESS_MODES) == models.ADDRESS_MODES
    assert set(models.DISPC1_FORMATS) == set(dispc1._FORMAT_NAMES)
    for formats in ("lvl5,lvl4,lvl3", "LVL4", "lvl5, lvl3", "lvl6", "", "lvl5,,lvl3", "3"):
        try:
            dispc1.parse_formats(formats)
            native_ok = True
        except ValueError:
            native_ok = False
        try:
            DmmParams(formats=formats)
            model_ok = True
        except ValueError:
            model_ok = False
        assert model_ok == native_ok, formats


def test_cli_options_are_the_model_fields() -> None:
    names = set(inspect.signature(bake_cmd).parameters)
    assert set(OmmParams.model_fields) <= names
    own = names - set(OmmParams.model_fields)
    assert own == {"mesh", "texture", "output", "raw_dir", "stats_json", "preview", "threads", "as_json"}


def test_cli_refuses_a_value_the_model_refuses(tmp_path: Path) -> None:
    mesh, texture = _obj(tmp_path)
    for args, message in (
        (["--format", "3"], "--format"),
        (["--promotion", "sometimes"], "--promotion"),
        (["--address", "wrap,tile"], "--address"),
        (["--border-alpha", "2"], "--border-alpha must be 0..1, not 2"),
    ):
        r = run("omm", "bake", str(mesh), "--texture", str(texture), *args)
        assert r.returncode == 2, (args, r.stderr)
        errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
        assert len(errors) == 1 and message in errors[0], r.stderr


def test_unknown_and_bad_options_are_named() -> None:
    with pytest.raises(TypeError, match="unknown OMM option 'adress'"):
        omm.native_options(adress="wrap")
    with pytest.raises(omm.OmmError, match="promotion must be one of"):
        omm.native_options(promotion=2)  # a format value where a promotion goes
    with pytest.raises(omm.OmmError, match="format must be one of 2, 4"):
        omm.native_options(format="force-opaque")
    with pytest.raises(TypeError, match="not both"):
        omm.native_options(address="wrap", address_u="clamp")


def test_address_is_normalised_in_params() -> None:
    assert normalise_params("omm", {"address": "clamp,clamp"})["address"] == "clamp"
    assert normalise_params("omm", {"address": "clamp,wrap"})["address"] == "clamp,wrap"


def test_dmm_cli_options_are_the_model_fields() -> None:
    from pydantic import ValidationError

    from microbake.api.cli._dmm import compress_cmd
    from microbake.api.models import DmmParams

    names = set(inspect.signature(compress_cmd).parameters)
    assert names - set(DmmParams.model_fields) == {"input", "output", "mesh", "threads", "as_json"}
    with pytest.raises(ValidationError, match="lvl9"):
        normalise_params("dmm-compress", {"formats": "lvl5,lvl9"})
