# Hand-kept stub of the nanobind module microbake._native (native/binding/module.cpp).
# tests/native/test_stub.py fails when this file and the module disagree.
import numpy as np
import numpy.typing as npt

class Canceled(Exception): ...

MAX_BARY_LEVEL: int
STD_PROPERTY_NAMES: tuple[str, ...]
STD_PROPERTY_IDS: tuple[tuple[int, int, int, int], ...]
CANONICAL_ORDER: tuple[int, ...]

def vertex_count(level: int) -> int: ...
def triangle_count(level: int) -> int: ...
def umajor_vertex_index(u: int, v: int, level: int) -> int: ...
def umajor_vertex(index: int, level: int) -> tuple[int, int]: ...
def bird_vertex_index(u: int, v: int, level: int) -> int: ...
def bird_vertex(index: int, level: int) -> tuple[int, int]: ...
def umajor_triangle_index(u: int, v: int, upper: int, level: int) -> int: ...
def umajor_triangle_cell(index: int, level: int) -> tuple[int, int, int]: ...
def umajor_triangle(index: int, level: int) -> tuple[int, int, int, int, int, int, int]: ...
def bird_triangle_index(u: int, v: int, upper: int, level: int) -> int: ...
def bird_triangle_cell(index: int, level: int) -> tuple[int, int, int]: ...
def bird_triangle(index: int, level: int) -> tuple[int, int, int, int, int, int, int]: ...
def bird_triangle_at(u: float, v: float, level: int) -> int: ...
def vertex_level(u: int, v: int, level: int) -> int: ...
def vertex_type(u: int, v: int, level: int) -> int: ...
def umajor_to_bird_vertices(level: int) -> npt.NDArray[np.uint32]: ...
def bird_vertices(level: int) -> npt.NDArray[np.uint32]: ...
def bird_triangles(level: int) -> npt.NDArray[np.uint32]: ...
def umajor_triangles(level: int) -> npt.NDArray[np.uint32]: ...
def block_splits(base_level: int, block_level: int) -> npt.NDArray[np.uint32]: ...
def std_property_info_size(property: int) -> int: ...
def std_property_element_size(property: int) -> int: ...

# (code, name, severity, property, table_index, group, triangle, value, expected, message)
_ProblemTuple = tuple[int, str, int, int, int, int, int, int, int, str]

def bary_validate(data: npt.NDArray[np.uint8]) -> tuple[dict[str, object], list[_ProblemTuple]]: ...

# (uuid words, byte offset, byte length, supercompression scheme, standard property or -1)
def bary_property_table(
    data: npt.NDArray[np.uint8],
) -> list[tuple[tuple[int, int, int, int], int, int, int, int]]: ...
def bary_serialize(
    properties: list[tuple[tuple[int, int, int, int], npt.NDArray[np.uint8], int, npt.NDArray[np.uint8]]],
) -> bytes: ...

# ---- DispC1 ----
def dispc1_decode_block(format: int, block: npt.NDArray[np.uint8], level: int) -> npt.NDArray[np.uint16]: ...
def dispc1_encode_block(
    format: int, level: int, ref: npt.NDArray[np.uint16], strategy: int
) -> tuple[bytes, npt.NDArray[np.uint16], int]: ...
def dispc1_decode_triangle(
    format: int, level: int, data: npt.NDArray[np.uint8], layout: int
) -> npt.NDArray[np.uint16]: ...
def dispc1_encode_triangle(
    format: int, level: int, ref: npt.NDArray[np.uint16], layout: int, strategy: int
) -> tuple[bytes, npt.NDArray[np.uint16], int]: ...

# (data, byte_offsets, block_formats, min_max (T, 2), decoded, histogram [(count, level, format)],
#  edge_mismatches, gate_failures)
def dispc1_compress_mesh(
    indices: npt.NDArray[np.uint32],
    levels: npt.NDArray[np.uint8],
    values: npt.NDArray[np.uint16],
    value_offsets: npt.NDArray[np.uint64] | None,
    layout: int,
    min_psnr: float,
    max_error: int,
    formats: int,
    lossless_boundary: int,
    threads: int,
    strategy: int,
    cancel: npt.NDArray[np.uint32] | None,
) -> tuple[
    bytes,
    npt.NDArray[np.uint32],
    npt.NDArray[np.uint16],
    npt.NDArray[np.uint16],
    npt.NDArray[np.uint16],
    list[tuple[int, int, int]],
    int,
    int,
]: ...
def dispc1_decompress_mesh(
    levels: npt.NDArray[np.uint8],
    data: npt.NDArray[np.uint8],
    byte_offsets: npt.NDArray[np.uint32],
    block_formats: npt.NDArray[np.uint16],
    layout: int,
    threads: int,
) -> npt.NDArray[np.uint16]: ...

# options: (cutoff, compare, opaque_above, filter, address_u, address_v, border_alpha,
#           format, promotion, special_indices, dedup, threads)
_OmmOptions = tuple[float, int, bool, int, int, int, float, int, int, bool, bool, int]

# (array, descriptors, indices, (T, O, UT, UO) micro-triangle counts, non-finite triangles, bakes)
def omm_bake(
    indices: npt.NDArray[np.uint32],
    uvs: npt.NDArray[np.float32],
    levels: npt.NDArray[np.uint8],
    images: list[npt.NDArray[np.float32] | npt.NDArray[np.uint8]],
    options: _OmmOptions,
    progress: npt.NDArray[np.uint64] | None,
    cancel: npt.NDArray[np.uint32] | None,
) -> tuple[bytes, bytes, npt.NDArray[np.int32], tuple[int, int, int, int], int, int]: ...
def omm_alpha_ranges(
    uv: npt.NDArray[np.float64], images: list[npt.NDArray[np.float32] | npt.NDArray[np.uint8]], options: _OmmOptions
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def grid_bird_triangles_at(
    u: npt.NDArray[np.float32], v: npt.NDArray[np.float32], level: int
) -> npt.NDArray[np.uint32]: ...

# ---- OMM preview (binding/preview.cpp, omm_preview.h) ----
MAX_PREVIEW_SIZE: int

# per primitive: (vertex ids, 3 per triangle; uvs, 2 per vertex; OMM or special index per
# triangle; 8-byte descriptor records; the packed array); size x size, 0 where no triangle
# covers the pixel centre, else 1 + the state there
def omm_render_preview(
    primitives: list[
        tuple[
            npt.NDArray[np.uint32],
            npt.NDArray[np.float32],
            npt.NDArray[np.int32],
            npt.NDArray[np.uint8],
            npt.NDArray[np.uint8],
        ]
    ],
    size: int,
    threads: int,
) -> npt.NDArray[np.uint8]: ...
