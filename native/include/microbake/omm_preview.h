// microbake/omm_preview.h - a picture of baked opacity micromaps over the UV square.
//
// The preview rasterises every triangle of one or more baked primitives into a square image
// over u, v in [0, 1): each pixel covered by a triangle holds the state of the
// micro-triangle under the pixel's centre, read from the baker's API-ready outputs (the
// per-triangle index buffer, the 8-byte descriptors and the packed array; special indices
// are uniform). The caller owns the output; nothing is allocated but per-call scratch, no
// global state is touched, and the image does not depend on the thread count.
//
// The rule, pixel by pixel (row 0 is v = 0, the texture's top row):
// - A triangle's UVs are moved by whole tiles so that the floor of their centroid is 0
//   (tile = floor((u0 + u1 + u2) / 3), likewise for v, in double; corner p = (uv - tile) *
//   size): a triangle of the tile [k, k+1)^2 lands in [0, 1)^2. Pixel (x, y) covers
//   [x, x+1) x [y, y+1) of p, and its centre is (x + 0.5, y + 0.5).
// - The centre is inside when its barycentrics (u weights corner 1, v corner 2, computed
//   in double from the corner differences, as below) are u >= 0, v >= 0, u + v <= 1:
//   edges and corners count, so neighbours share the pixels on their common edge and the
//   later one wins. Degenerate triangles (zero determinant) and triangles with a NaN/Inf
//   UV cover nothing.
// - The micro-triangle is bird_triangle_at(float(u), float(v), level) of the triangle's
//   block (bird_curve.h). A pixel shows the last triangle that covers it, primitives in
//   order and triangles in order within each.
// Barycentrics: e1 = p1 - p0, e2 = p2 - p0, det = e1.x e2.y - e1.y e2.x, r = c - p0,
// u = (r.x e2.y - r.y e2.x) / det, v = (e1.x r.y - e1.y r.x) / det (each a correctly
// rounded double operation in that order, so the image is the same on every machine).
#pragma once

#include <cstddef>
#include <cstdint>

namespace microbake::omm {

// One baked primitive, as omm::bake() wrote it (see omm.h).
struct PreviewPrimitive {
  uint32_t triangle_count = 0;
  const uint32_t* indices = nullptr;  // 3 vertex ids per triangle
  uint32_t vertex_count = 0;
  const float* uvs = nullptr;            // 2 per vertex
  const int32_t* omm_indices = nullptr;  // per triangle: OMM index, or special index -1..-4
  uint32_t omm_count = 0;
  const uint8_t* descriptors = nullptr;  // 8 bytes per OMM: u32 offset, u16 level, u16 format
  const uint8_t* array = nullptr;        // the packed states
  uint64_t array_size = 0;
};

struct PreviewOptions {
  uint32_t size = 0;     // the image is size x size pixels, 1..16384
  uint32_t threads = 1;  // at most the CPUs; the image never depends on it
};

enum class PreviewStatus : uint32_t {
  Ok = 0,
  BadSize = 1,        // size 0 or above 16384
  BadIndex = 2,       // a vertex id at or past vertex_count
  BadOmmIndex = 3,    // an OMM index at or past omm_count, or below -4
  BadDescriptor = 4,  // level above kMaxLevel, format not 1 or 2, or a block past array_size
};

inline constexpr uint32_t kMaxPreviewSize = 16384;

// Writes size * size bytes to `pixels` (row-major, row 0 at v = 0): 0 where no triangle
// covers the pixel's centre, else 1 + the micro-triangle's state (omm::State: 1 T, 2 O,
// 3 UT, 4 UO). Every input is checked before anything is drawn; on an error status
// `pixels` is left untouched. `pixels` must hold size * size bytes.
PreviewStatus render_preview(const PreviewPrimitive* primitives, uint32_t primitive_count,
                             const PreviewOptions& options, uint8_t* pixels);

}  // namespace microbake::omm
