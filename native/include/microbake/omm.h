// microbake/omm.h - opacity micromap baker: exact, conservative, multi-threaded.
//
// Normative description: ../shared/spec/opacity.md (states, packing, special indices,
// API-ready outputs) and bird-curve.md (micro-triangle order). All buffers are
// caller-owned; the baker allocates only internal scratch and touches no global state. The
// output does not depend on the thread count.
//
// Soundness: a known state (T or O) holds at every point of its micro-triangle for the
// sampler named in the options, exactly: nearest - every texel cell the closed
// micro-triangle touches; bilinear - the bilinear surface over the micro-triangle, whose
// extremes lie at its corners, at texel centres inside it, or on its edges (at crossings of
// the texel-centre grid lines or where the edge's quadratic is stationary). Everything else
// is unknown. Ties are exact: UNORM8 texels are compared in byte units against 255 * cutoff
// (both exact in double), values within rounding of the cutoff are re-evaluated with
// error-free arithmetic, and a point exactly at the cutoff is transparent under Greater,
// opaque under GreaterEqual; a value that cannot be placed exactly makes the micro-triangle
// unknown. Uniform regions are resolved high in the bird-curve hierarchy from per-cell side
// maps (a bilinear cell's four texels all on one side) and min/max pyramids of the texels
// (both built per tile on first use, so a call pays for the texels its triangles reach) and
// by a conservative box bound of the surface, so the work follows the alpha contour.
#pragma once

#include <cstddef>
#include <cstdint>

namespace microbake::omm {

inline constexpr uint32_t kMaxLevel = 12;

// States as stored (2 bits in 4-state blocks, 1 bit - T or O - in 2-state blocks).
enum class State : uint8_t { Transparent = 0, Opaque = 1, UnknownTransparent = 2, UnknownOpaque = 3 };
// Block formats (VkOpacityMicromapFormatEXT / D3D12 numbering).
enum class Format : uint16_t { TwoState = 1, FourState = 2 };
// Numbers as NVIDIA's OMM SDK enums (the reference vectors use them).
enum class Address : uint8_t { Wrap = 0, Mirror = 1, Clamp = 2, Border = 3, MirrorOnce = 4 };
enum class Filter : uint8_t { Nearest = 0, Linear = 1 };
enum class Promotion : uint8_t { Nearest = 0, ForceOpaque = 1, ForceTransparent = 2 };
// Opaque when alpha > cutoff (NVIDIA's default) or alpha >= cutoff (glTF MASK).
enum class Compare : uint8_t { Greater = 0, GreaterEqual = 1 };

// Special indices (per mesh triangle, instead of an OMM).
inline constexpr int32_t kFullyTransparent = -1;
inline constexpr int32_t kFullyOpaque = -2;
inline constexpr int32_t kFullyUnknownTransparent = -3;
inline constexpr int32_t kFullyUnknownOpaque = -4;

// Bytes of one block: max(1, 4^level * bits / 8).
constexpr uint32_t block_bytes(Format f, uint32_t level) {
  const uint64_t bits = (uint64_t(1) << (2 * level)) * (f == Format::TwoState ? 1 : 2);
  return bits < 8 ? 1u : uint32_t(bits / 8);
}

// One alpha image: width x height values, row-major, row 0 at v = 0 (v grows downwards, as
// in glTF); texel (x, y) covers u in [x, x+1)/width, v in [y, y+1)/height. Either floats
// (`alpha`) or UNORM8 bytes (`alpha_u8`, alpha = byte / 255 in float), not both.
struct Image {
  uint32_t width = 0, height = 0;
  const float* alpha = nullptr;
  const uint8_t* alpha_u8 = nullptr;
};

// The defaults are the initialisers (`BakeOptions{}`); the Python binding reads its defaults
// from them (microbake.omm.DEFAULTS), so they are spelled here only.
struct BakeOptions {
  float cutoff = 0.5f;
  Compare compare = Compare::Greater;
  bool opaque_above = true;  // false: the side below the cutoff is the opaque one
  Filter filter = Filter::Linear;
  Address address_u = Address::Wrap, address_v = Address::Wrap;
  float border_alpha = 0.0f;  // Address::Border outside the image
  Format format = Format::FourState;
  Promotion promotion = Promotion::ForceOpaque;
  bool special_indices = true;  // uniform blocks become special indices
  bool dedup = true;            // identical UV triangles bake once, identical blocks share an OMM
  uint32_t threads = 1;         // 0 or 1: one thread (at most the CPUs); the output never depends on it
  // Optional: another thread sets *cancel non-zero to stop the bake (BakeStatus::Canceled,
  // within one bake task per thread); read, never written, here.
  const uint32_t* cancel = nullptr;
};

struct BakeInput {
  uint32_t triangle_count = 0;
  const uint32_t* indices = nullptr;  // 3 per triangle
  uint32_t vertex_count = 0;
  const float* uvs = nullptr;       // 2 per vertex
  const uint8_t* levels = nullptr;  // per triangle, 0..kMaxLevel
  const Image* images = nullptr;    // mips 0..image_count-1: a known state must hold in each
  uint32_t image_count = 0;
};

// Upper bound of the array data for these levels (every triangle its own block).
uint64_t array_bound(const uint8_t* levels, uint32_t triangle_count, Format format);

struct BakeOutput {
  uint8_t* array = nullptr;  // array_bound() bytes
  uint64_t array_capacity = 0;
  uint8_t* descriptors = nullptr;  // 8 bytes per OMM: u32 offset, u16 level, u16 format; triangle_count records
  int32_t* indices = nullptr;      // per triangle: OMM index or special index
  // Optional, two counters another thread may read for a progress bar (8-byte aligned):
  // [0] micro-triangles baked so far, added atomically as each task ends; [1] the total of
  // the distinct bakes, stored once they are known.
  uint64_t* progress = nullptr;
};

enum class BakeStatus : uint32_t { Ok = 0, BadLevel = 1, BadIndex = 2, BadImage = 3, BufferTooSmall = 4, Canceled = 5 };

struct BakeResult {
  BakeStatus status = BakeStatus::Ok;
  uint64_t array_size = 0;
  uint32_t omm_count = 0;
  uint32_t nonfinite_triangles = 0;  // NaN/Inf UVs: special index -4
  uint32_t bakes = 0;                // distinct (UV triangle, level) pairs baked
  // micro-triangles per state over all mesh triangles (special indices expanded), as baked
  // before promotion of the 2-state format: [T, O, UT, UO]
  uint64_t states[4] = {0, 0, 0, 0};
};

// Bakes every triangle. Descriptors are ordered by block size, largest first, then by first
// use, so every block's offset is a multiple of its size.
BakeResult bake(const BakeInput& input, const BakeOptions& options, const BakeOutput& output);

// The alpha's exact minimum and maximum over each closed triangle (uv: 6 doubles per
// triangle) for the sampler of `options`, over all images: what the baker's leaf test
// decides from, for tests and tools. min_alpha / max_alpha: `count` entries each.
void alpha_ranges(uint32_t count, const double* uv, const Image* images, uint32_t image_count,
                  const BakeOptions& options, double* min_alpha, double* max_alpha);

}  // namespace microbake::omm
