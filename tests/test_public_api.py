"""The public surface is exactly each module's __all__; a change here is a deliberate one."""

from __future__ import annotations

from microbake import bary, cancel, dispc1, dmm, errors, files, gltf, grid, images, obj, omm, omm_assets

BARY = {
    "GROUP_DTYPE",
    "GROUP_HISTOGRAM_DTYPE",
    "GROUP_MIP_DTYPE",
    "HISTOGRAM_ENTRY_DTYPE",
    "MESH_GROUP_DTYPE",
    "TRIANGLE_DTYPE",
    "TRIANGLE_MIP_DTYPE",
    "BaryError",
    "BaryFile",
    "BlockFormatDispC1",
    "BlockFormatOpaC1",
    "ElementInfo",
    "Format",
    "Problem",
    "Property",
    "StdProperty",
    "ValueFrequency",
    "ValueLayout",
    "ValuesInfo",
    "build",
    "format_uuid",
    "from_bytes",
    "open",
    "summary",
    "validate",
}
GRID = {
    "MAX_LEVEL",
    "VertexType",
    "bird_triangle",
    "bird_triangle_at",
    "bird_triangle_cell",
    "bird_triangle_index",
    "bird_triangles_table",
    "bird_vertex",
    "bird_vertex_index",
    "bird_vertices_table",
    "block_splits",
    "triangle_count",
    "umajor_to_bird_table",
    "umajor_triangle",
    "umajor_triangle_cell",
    "umajor_triangle_index",
    "umajor_triangles_table",
    "umajor_vertex",
    "umajor_vertex_index",
    "vertex_count",
    "vertex_level",
    "vertex_type",
}


def test_bary_public_api() -> None:
    assert set(bary.__all__) == BARY
    assert all(hasattr(bary, name) for name in bary.__all__)


def test_grid_public_api() -> None:
    assert set(grid.__all__) == GRID
    assert all(hasattr(grid, name) for name in grid.__all__)


def test_dispc1_and_dmm_public_api() -> None:
    assert set(dispc1.__all__) == {
        "BlockFormat", "CompressedMesh", "DispC1Error", "block_bytes", "block_count", "block_level",
        "compress_mesh", "decode_block", "decode_triangle", "decompress_mesh", "encode_block", "encode_triangle",
        "parse_formats", "stats", "triangle_bytes",
    }  # fmt: skip
    assert set(dmm.__all__) == {
        "DmmError", "compress_bary", "decompress_bary", "read_mesh_triangles", "read_obj_triangles",
        "MIP_LEVEL", "MIP_MIN_LEVEL", "mip_values", "pack_r11", "unpack_r11",
    }  # fmt: skip
    assert all(hasattr(dispc1, n) for n in dispc1.__all__) and all(hasattr(dmm, n) for n in dmm.__all__)


def test_omm_public_api() -> None:
    assert set(omm.__all__) == {
        "ADDRESS_MODES", "DESCRIPTOR_DTYPE", "MAX_LEVEL", "NOTHING_TO_STORE", "USAGE_DTYPE", "Bake", "OmmError",
        "State", "alpha_ranges", "auto_levels", "bake", "block_bytes", "decode_block", "to_bary",
        "DEFAULTS", "OPTIONS", "VOCABULARY", "native_options", "parse_address",
    }  # fmt: skip
    assert all(hasattr(omm, n) for n in omm.__all__)


def test_asset_modules_public_api() -> None:
    assert set(gltf.__all__) == {
        "COMPONENT_DTYPES",
        "MAX_BYTES",
        "OMM_EXTENSION",
        "Document",
        "GltfError",
        "atomic_write",
        "check",
        "load",
        "load_bytes",
        "resolve_uri",
    }
    assert set(images.__all__) == {
        "MAX_PIXELS",
        "Alpha",
        "ImageError",
        "load_alpha",
        "load_alpha_bytes",
        "mip_chain",
        "save_png",
    }
    assert set(omm_assets.__all__) == {
        "EXTENSION", "MAX_TRIANGLES", "AssetBake", "BakedPrimitive", "bake_asset", "read_obj", "render_preview",
        "write_raw",
    }  # fmt: skip
    assert set(files.__all__) == {"AtomicFile", "atomic_write", "fsync_dir", "move_into_place"}
    assert set(obj.__all__) == {"ObjError", "ObjMesh", "read_obj"}
    for m in (gltf, images, omm_assets, files, obj):
        assert all(hasattr(m, n) for n in m.__all__)


def test_namespaced_import_names() -> None:
    import microbake.api
    import microbake.api.cli
    import microbake.service
    import microbake.worker

    assert microbake.api.cli.app.info.name == "microbake"
    import importlib

    assert microbake.service.__all__ == ["app", "config", "db", "deps", "gc", "queue", "reaper", "store"]
    assert microbake.worker.__all__ == ["celery_app", "pipeline", "runner"]
    for pkg in ("service", "worker"):
        for name in getattr(microbake, pkg).__all__:
            importlib.import_module(f"microbake.{pkg}.{name}")
    import microbake.api.models as models

    assert {"Asset", "Job", "JobCreate", "JobList", "Problem", "normalise_params"} <= set(models.__all__)


def test_errors_and_cancel_public_api() -> None:
    assert set(errors.__all__) == {"Canceled", "InputError", "LimitExceeded", "MicrobakeError"}
    assert set(cancel.__all__) == {"CancelToken", "Canceled"}


def test_one_exception_root_every_reader_raises_an_input_error() -> None:
    from microbake.worker.pipeline import JobInputError

    for cls in (bary.BaryError, gltf.GltfError, images.ImageError, omm.OmmError, dmm.DmmError, dispc1.DispC1Error):
        assert issubclass(cls, errors.InputError) and issubclass(cls, ValueError), cls
    assert issubclass(JobInputError, errors.InputError)
    assert issubclass(errors.InputError, errors.MicrobakeError) and issubclass(errors.Canceled, errors.MicrobakeError)
    assert cancel.Canceled is errors.Canceled
