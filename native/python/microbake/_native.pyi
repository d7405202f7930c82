# Hand-kept stub of the nanobind module microbake._native (native/binding/*.cpp), with the
# tuple types spelled out. `mypy.stubtest microbake._native` (tests/native/test_stub.py, in
# make test) fails when this file and the module disagree.
import enum

import numpy as np
import numpy.typing as npt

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

class BaryWriteStatus(enum.IntEnum):
    Ok = 0
    BufferTooSmall = 1
    DuplicateStandard = 2
    BadAlignment = 3
    TooLarge = 4

def bary_validate(data: npt.NDArray[np.uint8]) -> tuple[dict[str, object], list[_ProblemTuple]]: ...

# (uuid words, byte offset, byte length, supercompression scheme, standard property or -1)
def bary_property_table(
    data: npt.NDArray[np.uint8],
) -> list[tuple[tuple[int, int, int, int], int, int, int, int]]: ...
def bary_serialize(
    properties: list[tuple[tuple[int, int, int, int], npt.NDArray[np.uint8], int, npt.NDArray[np.uint8]]],
) -> bytes: ...

# ---- DispC1 ----
class DispC1Strategy(enum.IntEnum):
    Reference = 0
    Optimized = 1

class DispC1Layout(enum.IntEnum):
    UMajor = 1
    BirdCurve = 2

class DispC1MeshStatus(enum.IntEnum):
    Ok = 0
    LevelJump = 1
    BadLevel = 2
    BufferTooSmall = 3
    NoFormat = 4
    BadValue = 5
    Canceled = 6

class DispC1CompressOptions:
    """dispc1::CompressOptions; a new one holds the C++ defaults."""

    min_psnr: float
    max_error: int
    formats: int
    lossless_boundary: int
    threads: int
    strategy: DispC1Strategy
    def __init__(self) -> None: ...

class DispC1Encoded:
    @property
    def data(self) -> bytes: ...
    @property
    def decoded(self) -> npt.NDArray[np.uint16]: ...
    @property
    def sse(self) -> int: ...

class DispC1CompressedMesh:
    @property
    def data(self) -> bytes: ...
    @property
    def byte_offsets(self) -> npt.NDArray[np.uint32]: ...
    @property
    def block_formats(self) -> npt.NDArray[np.uint16]: ...
    @property
    def min_max(self) -> npt.NDArray[np.uint16]: ...
    @property
    def decoded(self) -> npt.NDArray[np.uint16]: ...
    @property
    def histogram(self) -> list[tuple[int, int, int]]: ...  # (count, level, block format)
    @property
    def edge_mismatches(self) -> int: ...
    @property
    def gate_failures(self) -> int: ...

def dispc1_decode_block(format: int, block: npt.NDArray[np.uint8], level: int) -> npt.NDArray[np.uint16]: ...
def dispc1_encode_block(
    format: int, level: int, ref: npt.NDArray[np.uint16], strategy: DispC1Strategy
) -> DispC1Encoded: ...
def dispc1_decode_triangle(
    format: int, level: int, data: npt.NDArray[np.uint8], layout: DispC1Layout
) -> npt.NDArray[np.uint16]: ...
def dispc1_encode_triangle(
    format: int, level: int, ref: npt.NDArray[np.uint16], layout: DispC1Layout, strategy: DispC1Strategy
) -> DispC1Encoded: ...
def dispc1_compress_mesh(
    indices: npt.NDArray[np.uint32],
    levels: npt.NDArray[np.uint8],
    values: npt.NDArray[np.uint16],
    value_offsets: npt.NDArray[np.uint64] | None,
    layout: DispC1Layout,
    options: DispC1CompressOptions,
    cancel: npt.NDArray[np.uint32] | None,
) -> DispC1CompressedMesh: ...
def dispc1_decompress_mesh(
    levels: npt.NDArray[np.uint8],
    data: npt.NDArray[np.uint8],
    byte_offsets: npt.NDArray[np.uint32],
    block_formats: npt.NDArray[np.uint16],
    layout: DispC1Layout,
    threads: int,
) -> npt.NDArray[np.uint16]: ...

# ---- OMM ----
class OmmCompare(enum.Enum):
    Greater = 0
    GreaterEqual = 1

class OmmFilter(enum.Enum):
    Nearest = 0
    Linear = 1

class OmmAddress(enum.Enum):
    Wrap = 0
    Mirror = 1
    Clamp = 2
    Border = 3
    MirrorOnce = 4

class OmmFormat(enum.Enum):
    TwoState = 1
    FourState = 2

class OmmPromotion(enum.Enum):
    Nearest = 0
    ForceOpaque = 1
    ForceTransparent = 2

class OmmBakeStatus(enum.IntEnum):
    Ok = 0
    BadLevel = 1
    BadIndex = 2
    BadImage = 3
    BufferTooSmall = 4
    Canceled = 5

class OmmBakeOptions:
    """omm::BakeOptions; a new one holds the C++ defaults."""

    cutoff: float
    compare: OmmCompare
    opaque_above: bool
    filter: OmmFilter
    address_u: OmmAddress
    address_v: OmmAddress
    border_alpha: float
    format: OmmFormat
    promotion: OmmPromotion
    special_indices: bool
    dedup: bool
    threads: int
    def __init__(self) -> None: ...

class OmmBake:
    @property
    def array(self) -> bytes: ...
    @property
    def descriptors(self) -> bytes: ...
    @property
    def indices(self) -> npt.NDArray[np.int32]: ...
    @property
    def states(self) -> tuple[int, int, int, int]: ...  # (T, O, UT, UO) micro-triangles
    @property
    def omm_count(self) -> int: ...
    @property
    def nonfinite_triangles(self) -> int: ...
    @property
    def bakes(self) -> int: ...

def omm_bake(
    indices: npt.NDArray[np.uint32],
    uvs: npt.NDArray[np.float32],
    levels: npt.NDArray[np.uint8],
    images: list[npt.NDArray[np.float32] | npt.NDArray[np.uint8]],
    options: OmmBakeOptions,
    progress: npt.NDArray[np.uint64] | None,
    cancel: npt.NDArray[np.uint32] | None,
) -> OmmBake: ...
def omm_alpha_ranges(
    uv: npt.NDArray[np.float64], images: list[npt.NDArray[np.float32] | npt.NDArray[np.uint8]], options: OmmBakeOptions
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
