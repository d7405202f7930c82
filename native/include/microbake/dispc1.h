// microbake/dispc1.h - DispC1 block-compressed displacement: block codec and mesh codec.
//
// Normative description: ../shared/spec/dispc1.md (bit layout, decoder, block splits) and
// watertightness.md. Values are UNORM11 (0..2047) in uint16_t. All buffers are caller-owned;
// the functions allocate only internal scratch and touch no global state.
//
// Block codec: one block of format F holds the vertex_count(block_level(F)) values of one
// (sub)triangle in its bird-curve order. Triangle codec: a base triangle of level L (0..5) is
// one block when L <= F (levels above L unused, written as zero) and 4^(L-F) blocks, in bird
// split order, when L > F. The decoder is bit-exact with NVIDIA's (wraps mod 2048, ignores
// reserved bits); the encoder writes zero into every bit it does not use.
#pragma once

#include <cstddef>
#include <cstdint>

namespace microbake::dispc1 {

enum class BlockFormat : uint32_t { Lvl3Pack512 = 1, Lvl4Pack1024 = 2, Lvl5Pack1024 = 3 };
inline constexpr uint32_t kMaxLevel = 5;

constexpr bool is_valid(BlockFormat f) {
  return uint32_t(f) >= 1 && uint32_t(f) <= 3;
}
// Subdivision level of one block: 3, 4, 5.
constexpr uint32_t block_level(BlockFormat f) {
  return uint32_t(f) + 2;
}
// 64, 128, 128.
constexpr uint32_t block_bytes(BlockFormat f) {
  return f == BlockFormat::Lvl3Pack512 ? 64 : 128;
}
// Blocks of a base triangle of `level`: 4^max(0, level - block_level).
constexpr uint32_t block_count(BlockFormat f, uint32_t level) {
  return level > block_level(f) ? 1u << (2 * (level - block_level(f))) : 1u;
}
constexpr uint32_t triangle_bytes(BlockFormat f, uint32_t level) {
  return block_count(f, level) * block_bytes(f);
}

// Value order of a triangle's values (numbers as .bary's ValueLayout).
enum class Layout : uint32_t { UMajor = 1, BirdCurve = 2 };

// Encoder strategies. Reference reproduces NVIDIA's encoder byte for byte: per level and
// vertex type the smallest shift that lets every exact correction fit (clamped to the
// format's maximum), then per vertex the correction with the least |error| (ties to the lower
// correction). Optimized also tries, for the finest level, each type's shift minus one and
// keeps whichever has the least squared error; it never returns a block (a triangle, for
// several blocks) with a larger squared error than Reference's.
enum class Strategy : uint32_t { Reference = 0, Optimized = 1 };

// ---- block codec ----------------------------------------------------------------------
// The first set bit of a block that decode_block(f, level) does not read (reserved bits and,
// below the block level, the fields of finer levels and of shifts the level does not read), or
// UINT32_MAX when every set bit is read. Encoders write zeros there.
uint32_t first_unread_bit(BlockFormat f, uint32_t level, const uint8_t* block);

// Decodes one block (block_bytes(f) bytes) of a triangle of `level` (<= block_level(f)) into
// vertex_count(level) values, bird order. Below the block level it follows NVIDIA's sub-level
// rule (dispc1.md): the format's corrections, the shift fields chosen by `level`.
void decode_block(BlockFormat f, uint32_t level, const uint8_t* block, uint16_t* values);

// Encodes the vertex_count(level) values `ref` (bird order, level <= block_level(f), values
// <= 2047) into one block of block_bytes(f) bytes (below the block level: shifts that fit the
// fields decode_block reads for `level`, zeros elsewhere). Writes the decoded values
// (vertex_count(level)) to `decoded` if not null. Returns the sum of squared errors.
uint64_t encode_block(BlockFormat f, uint32_t level, const uint16_t* ref, Strategy strategy, uint8_t* block,
                      uint16_t* decoded);

// ---- triangle codec ---------------------------------------------------------------------
// Decodes a base triangle of `level` (0..5) from triangle_bytes(f, level) bytes at `data`
// into vertex_count(level) values in `layout` order.
void decode_triangle(BlockFormat f, uint32_t level, const uint8_t* data, Layout layout, uint16_t* values);

// Encodes vertex_count(level) values in `layout` order into triangle_bytes(f, level) bytes.
// `decoded` (optional) receives the decoded values in `layout` order. Returns the sum of
// squared errors.
uint64_t encode_triangle(BlockFormat f, uint32_t level, const uint16_t* ref, Layout layout, Strategy strategy,
                         uint8_t* data, uint16_t* decoded);

// ---- mesh codec -------------------------------------------------------------------------
// Every struct has default member initialisers: `Struct{}` (or a zeroed one, for the fields
// where zero is the default: formats, threads, lossless_boundary, pointers) is the default set,
// and the Python binding reads its defaults from them.
struct MeshInput {
  uint32_t triangle_count = 0;
  const uint32_t* indices = nullptr;        // 3 vertex ids per triangle (W, U, V corners), for adjacency
  const uint8_t* levels = nullptr;          // per triangle, 0..5
  const uint16_t* values = nullptr;         // per triangle vertex_count(level) values, back to back
  const uint64_t* value_offsets = nullptr;  // per triangle start in `values`; nullptr: back to back in order
  Layout layout = Layout::BirdCurve;        // order of each triangle's values
};

struct CompressOptions {
  float min_psnr = 50.0f;          // per block, 10 log10(2048^2 / MSE), block-edge vertices weighted 1/2; <= 0: off
  int32_t max_error = -1;          // >= 0: every vertex within this |error| (replaces the PSNR gate); < 0: off
  uint32_t formats = 0;            // bit f set: BlockFormat f allowed (0 -> all three)
  uint32_t lossless_boundary = 0;  // 0: off; 1: mesh-boundary edges decode exactly (all edge vertices);
                                   // 2: only their even vertices (NVIDIA's requireLosslessMeshEdges)
  uint32_t threads = 1;            // 0 or 1: one thread (at most the CPUs); the output never depends on it
  Strategy strategy = Strategy::Optimized;
  // Optional: another thread sets *cancel non-zero to stop the call (MeshStatus::Canceled
  // within about one triangle's encode per thread); read, never written, here.
  const uint32_t* cancel = nullptr;
};

struct MeshOutput {
  uint8_t* data = nullptr;  // compressed values; capacity >= compressed_bound()
  uint64_t data_capacity = 0;
  uint32_t* byte_offsets = nullptr;   // per triangle
  uint16_t* block_formats = nullptr;  // per triangle
  uint16_t* min_max = nullptr;        // per triangle decoded {min, max}
  uint16_t* decoded = nullptr;        // optional: decoded values, same layout and offsets as the input
};

enum class MeshStatus : uint32_t {
  Ok = 0,
  LevelJump = 1,  // neighbours more than one level apart; see conflicts
  BadLevel = 2,   // a level above 5
  BufferTooSmall = 3,
  NoFormat = 4,  // no allowed format
  BadValue = 5,  // an input value above 2047
  Canceled = 6,  // *options.cancel was set; the outputs hold nothing usable
};

struct MeshResult {
  MeshStatus status = MeshStatus::Ok;
  uint64_t data_size = 0;                     // bytes written to data
  uint64_t histogram[kMaxLevel + 1][4] = {};  // triangles per (level, block format)
  uint32_t conflict_count = 0;                // LevelJump: offending neighbour pairs found
  uint32_t edge_mismatches = 0;               // shared-edge vertices that could not be made equal (0 when watertight)
  uint32_t gate_failures = 0;                 // triangles that met no quality gate and took the last format
};

// Upper bound of the compressed size for these levels (every triangle in its largest allowed
// format, 128-byte aligned).
uint64_t compressed_bound(const uint8_t* levels, uint32_t triangle_count, uint32_t formats);

// Compresses a mesh watertight: formats are tried per level from low to high, most compact
// first; a triangle takes the first format whose every block meets the gate and whose
// constrained vertices (edges shared with already coded neighbours, mesh boundary with
// lossless_boundary) decode exactly. Neighbours must be at most one level apart: coarser
// edges are coded first and fix the finer side's even edge vertices. Triangles with a
// 128-byte format start at multiples of 128. `conflicts` (2 triangle ids per pair, capacity
// pairs) receives offending pairs on LevelJump.
MeshResult compress_mesh(const MeshInput& input, const CompressOptions& options, const MeshOutput& output,
                         uint32_t* conflicts, uint32_t conflict_capacity);

// Decodes every triangle: `values` receives vertex_count(level) values per triangle at
// value_offsets (or back to back), in `layout` order.
void decompress_mesh(uint32_t triangle_count, const uint8_t* levels, const uint8_t* data, const uint32_t* byte_offsets,
                     const uint16_t* block_formats, Layout layout, const uint64_t* value_offsets, uint16_t* values,
                     uint32_t threads);

}  // namespace microbake::dispc1
