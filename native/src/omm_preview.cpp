// The OMM preview rasteriser (omm_preview.h): the image in bands of rows, each band drawing
// every triangle that reaches it, last triangle first, into the pixels still empty: so each
// pixel shows the last triangle (in order) that covers it, and its state is looked up once.
// Triangles hidden under a later one with the same UVs are skipped. A pixel belongs to one
// band, so the image is the same on every thread count.
#include "microbake/omm_preview.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <vector>

#include "microbake/bird_curve.h"
#include "microbake/omm.h"
#include "workers.h"

namespace microbake::omm {
namespace {

// A triangle ready to draw: its first corner and edges in pixel units, the pixel box it may
// cover (clipped to the image) and where its states are.
struct SetUp {
  double p0x, p0y, e1x, e1y, e2x, e2y, det;
  double cx[3], cy[3];     // the corners, for the columns a row may cover
  double slope[3];         // dx / dy of edge c -> c + 1 (0 when horizontal)
  bool narrow;             // coordinates small enough for the row spans (see columns())
  int32_t x0, y0, x1, y1;  // [x0, x1) x [y0, y1); empty when x0 >= x1 (nothing to draw)
  const uint8_t* block;    // nullptr: uniform, `state`
  const uint16_t* table;   // u-major cell -> bird index at `level`, or nullptr (computed)
  uint32_t level, format;
  uint8_t state;
};

struct Descriptor {
  uint32_t offset;
  uint16_t level, format;
};

Descriptor descriptor(const uint8_t* records, uint32_t i) {
  Descriptor d;
  std::memcpy(&d.offset, records + 8 * uint64_t(i), 4);
  std::memcpy(&d.level, records + 8 * uint64_t(i) + 4, 2);
  std::memcpy(&d.format, records + 8 * uint64_t(i) + 6, 2);
  return d;
}

PreviewStatus check(const PreviewPrimitive& p) {
  for (uint64_t k = 0; k < uint64_t(p.triangle_count) * 3; ++k)
    if (p.indices[k] >= p.vertex_count) return PreviewStatus::BadIndex;
  for (uint32_t t = 0; t < p.triangle_count; ++t) {
    const int32_t m = p.omm_indices[t];
    if (m < kFullyUnknownOpaque || (m >= 0 && uint32_t(m) >= p.omm_count)) return PreviewStatus::BadOmmIndex;
  }
  for (uint32_t i = 0; i < p.omm_count; ++i) {
    const Descriptor d = descriptor(p.descriptors, i);
    if (d.level > kMaxLevel || (d.format != 1 && d.format != 2)) return PreviewStatus::BadDescriptor;
    if (uint64_t(d.offset) + block_bytes(Format(d.format), d.level) > p.array_size) return PreviewStatus::BadDescriptor;
  }
  return PreviewStatus::Ok;
}

// The pixel column or row where a box edge lands, clamped to [0, size] before it becomes
// an integer (a far-away UV gives a box edge far outside the image).
// Row spans are used while every corner is within this many pixels of the origin: there
// the exact test's rounding moves a decision by less than 1e-8 pixel, far inside the spans'
// margin kSpanMargin.
constexpr double kSpanLimit = double(1 << 24);
constexpr double kSpanMargin = 1.0 / 1024;
// Levels up to this one look bird indices up in a table (4^level entries) built per call.
constexpr uint32_t kTableLevel = 6;

int32_t clamp_edge(double v, int32_t size) {
  if (!(v > 0.0)) return 0;
  if (v >= double(size)) return size;
  return int32_t(v);
}

using Tables = std::array<std::vector<uint16_t>, kTableLevel + 1>;

// The bird index of every u-major cell, for each level up to kTableLevel that a block of the
// primitives has.
Tables bird_tables(const PreviewPrimitive* primitives, uint32_t count) {
  Tables tables;
  for (uint32_t k = 0; k < count; ++k)
    for (uint32_t i = 0; i < primitives[k].omm_count; ++i) {
      const uint32_t level = descriptor(primitives[k].descriptors, i).level;
      if (level > kTableLevel || !tables[level].empty()) continue;
      std::vector<uint16_t>& table = tables[level];
      table.resize(triangle_count(level));
      const uint32_t n = 1u << level;
      for (uint32_t u = 0; u < n; ++u)
        for (uint32_t v = 0; u + v < n; ++v)
          for (uint32_t upper = 0; upper < 2 && u + v + upper < n; ++upper)
            table[umajor_triangle_index({u, v, upper}, level)] = uint16_t(bird_triangle_index({u, v, upper}, level));
    }
  return tables;
}

SetUp set_up(const PreviewPrimitive& p, uint32_t t, uint32_t size, const Tables& tables) {
  SetUp s{};
  s.x0 = s.x1 = 0;  // nothing to draw until the checks below pass
  double q[3][2];
  for (int c = 0; c < 3; ++c) {
    const uint32_t vtx = p.indices[3 * uint64_t(t) + c];
    q[c][0] = double(p.uvs[2 * uint64_t(vtx)]);
    q[c][1] = double(p.uvs[2 * uint64_t(vtx) + 1]);
    if (!std::isfinite(q[c][0]) || !std::isfinite(q[c][1])) return s;
  }
  double px[3][2];
  for (int a = 0; a < 2; ++a) {
    const double tile = std::floor((q[0][a] + q[1][a] + q[2][a]) / 3.0);  // the centroid's tile
    for (int c = 0; c < 3; ++c) px[c][a] = (q[c][a] - tile) * double(size);
  }
  const double lo_x = std::min({px[0][0], px[1][0], px[2][0]}), hi_x = std::max({px[0][0], px[1][0], px[2][0]});
  const double lo_y = std::min({px[0][1], px[1][1], px[2][1]}), hi_y = std::max({px[0][1], px[1][1], px[2][1]});
  const int32_t n = int32_t(size);
  const int32_t x0 = clamp_edge(std::floor(lo_x), n), x1 = clamp_edge(std::ceil(hi_x), n);
  const int32_t y0 = clamp_edge(std::floor(lo_y), n), y1 = clamp_edge(std::ceil(hi_y), n);
  s.p0x = px[0][0];
  s.p0y = px[0][1];
  s.e1x = px[1][0] - px[0][0];
  s.e1y = px[1][1] - px[0][1];
  s.e2x = px[2][0] - px[0][0];
  s.e2y = px[2][1] - px[0][1];
  s.det = s.e1x * s.e2y - s.e1y * s.e2x;
  s.narrow = true;
  for (int c = 0; c < 3; ++c) {
    s.cx[c] = px[c][0], s.cy[c] = px[c][1];
    s.narrow = s.narrow && std::abs(px[c][0]) < kSpanLimit && std::abs(px[c][1]) < kSpanLimit;
  }
  for (int c = 0; c < 3; ++c) {
    const double dy = px[(c + 1) % 3][1] - px[c][1];
    s.slope[c] = dy != 0.0 ? (px[(c + 1) % 3][0] - px[c][0]) / dy : 0.0;
  }
  if (x0 >= x1 || y0 >= y1 || s.det == 0.0 || !std::isfinite(s.det)) return s;
  const int32_t m = p.omm_indices[t];
  if (m < 0) {
    s.block = nullptr;
    s.state = uint8_t(-m - 1);
  } else {
    const Descriptor d = descriptor(p.descriptors, uint32_t(m));
    s.block = p.array + d.offset;
    s.level = d.level;
    s.table = d.level <= kTableLevel ? tables[d.level].data() : nullptr;
    s.format = d.format;
  }
  s.x0 = x0, s.y0 = y0, s.x1 = x1, s.y1 = y1;
  return s;
}

// The columns [first, last) of row y whose centres can be inside: those within kSpanMargin
// of the triangle's x-range over the strip of half-height kSpanMargin around the centre line
// (the union of its edges' x-ranges within the strip). Only a speed-up: every centre it
// leaves out is at least kSpanMargin from the triangle, and the exact test decides the rest.
void columns(const SetUp& s, int32_t y, int32_t& first, int32_t& last) {
  first = s.x0, last = s.x1;
  if (!s.narrow) return;
  const double top = double(y) + 0.5 - kSpanMargin, bottom = double(y) + 0.5 + kSpanMargin;
  double lo = INFINITY, hi = -INFINITY;
  for (int c = 0; c < 3; ++c) {
    const int d = c == 2 ? 0 : c + 1;
    const double ya = std::min(s.cy[c], s.cy[d]), yb = std::max(s.cy[c], s.cy[d]);
    const double a = std::max(top, ya), b = std::min(bottom, yb);
    if (!(a <= b)) continue;  // the edge misses the strip
    // x at the ends of the edge's part in the strip (a horizontal edge: both its ends)
    const double xa = ya == yb ? s.cx[c] : s.cx[c] + (a - s.cy[c]) * s.slope[c];
    const double xb = ya == yb ? s.cx[d] : s.cx[c] + (b - s.cy[c]) * s.slope[c];
    lo = std::min({lo, xa, xb}), hi = std::max({hi, xa, xb});
  }
  if (!(lo <= hi)) {
    last = first;  // the strip misses the triangle
    return;
  }
  // centres x + 0.5 in [lo - margin, hi + margin]: x from ceil(lo - margin - 0.5) (floor,
  // from the truncation of a value clamped to the box: a column early at worst) to
  // floor(hi + margin - 0.5)
  first = std::max(first, clamp_edge(lo - kSpanMargin - 0.5, s.x1));
  last = std::min(last, clamp_edge(hi + kSpanMargin + 0.5, s.x1));
}

void draw(const SetUp& s, int32_t row_begin, int32_t row_end, uint32_t size, uint8_t* pixels) {
  const int32_t y_begin = std::max(s.y0, row_begin), y_end = std::min(s.y1, row_end);
  for (int32_t y = y_begin; y < y_end; ++y) {
    const double ry = (double(y) + 0.5) - s.p0y;
    uint8_t* row = pixels + uint64_t(y) * size;
    int32_t first, last;
    columns(s, y, first, last);
    for (int32_t x = first; x < last; ++x) {
      if (row[x]) continue;  // drawn: a later triangle covers it
      // the barycentrics of omm_preview.h, operation for operation
      const double rx = (double(x) + 0.5) - s.p0x;
      const double u = (rx * s.e2y - ry * s.e2x) / s.det;
      if (!(u >= 0.0)) continue;
      const double v = (s.e1x * ry - s.e1y * rx) / s.det;
      if (!(v >= 0.0 && u + v <= 1.0)) continue;
      uint32_t state = s.state;
      if (s.block) {
        const GridCell cell = grid_cell_at(float(u), float(v), s.level);  // bird_triangle_at's cell
        const uint32_t i = s.table ? s.table[umajor_triangle_index(cell, s.level)] : bird_triangle_index(cell, s.level);
        state = s.format == 1 ? (s.block[i >> 3] >> (i & 7)) & 1u : (s.block[i >> 2] >> (2 * (i & 3))) & 3u;
      }
      row[x] = uint8_t(1 + state);
    }
  }
}

// The UVs of triangle t of p, corner by corner, as bits (equal keys: the same pixels).
struct UvKey {
  uint32_t bits[6];
  bool operator==(const UvKey&) const = default;
};

UvKey uv_key(const PreviewPrimitive& p, uint32_t t) {
  UvKey key;
  for (int c = 0; c < 3; ++c) std::memcpy(&key.bits[2 * c], p.uvs + 2 * uint64_t(p.indices[3 * uint64_t(t) + c]), 8);
  return key;
}

// Per triangle (primitives back to back), 1 when a later triangle has the same UVs corner for
// corner: it covers exactly the same pixels (the same operations on the same numbers) and is
// drawn over it, so the earlier one cannot show. Meshes repeat UV triangles (instanced
// leaves: GlassVaseFlowers has 3818 triangles over 1698 distinct ones). Empty (nothing
// skipped) above kMaxDedup triangles, where the table would outgrow its use.
constexpr uint64_t kMaxDedup = uint64_t(1) << 22;

std::vector<uint8_t> hidden_duplicates(const PreviewPrimitive* primitives, uint32_t count, uint64_t total) {
  std::vector<uint8_t> hidden;
  if (total == 0 || total > kMaxDedup) return hidden;
  hidden.assign(total, 0);
  uint64_t slots = 1;
  while (slots < 2 * total) slots *= 2;
  struct Slot {
    uint32_t primitive, triangle;  // primitive == UINT32_MAX: empty
  };
  std::vector<Slot> table(slots, Slot{UINT32_MAX, 0});
  uint64_t first = total;
  for (uint32_t k = count; k-- > 0;) {  // last triangle first: the one that shows is met first
    const PreviewPrimitive& p = primitives[k];
    first -= p.triangle_count;
    for (uint32_t t = p.triangle_count; t-- > 0;) {
      const UvKey key = uv_key(p, t);
      uint64_t h = 0x9E3779B97F4A7C15ull;
      for (const uint32_t b : key.bits) h = (h ^ b) * 0xFF51AFD7ED558CCDull;
      for (uint64_t i = (h ^ (h >> 29)) & (slots - 1);; i = (i + 1) & (slots - 1)) {
        Slot& slot = table[i];
        if (slot.primitive == UINT32_MAX) {
          slot = {k, t};
          break;
        }
        if (uv_key(primitives[slot.primitive], slot.triangle) == key) {
          hidden[first + t] = 1;
          break;
        }
      }
    }
  }
  return hidden;
}

}  // namespace

PreviewStatus render_preview(const PreviewPrimitive* primitives, uint32_t primitive_count,
                             const PreviewOptions& options, uint8_t* pixels) {
  const uint32_t size = options.size;
  if (size == 0 || size > kMaxPreviewSize) return PreviewStatus::BadSize;
  uint64_t total = 0;
  for (uint32_t k = 0; k < primitive_count; ++k) {
    const PreviewStatus st = check(primitives[k]);
    if (st != PreviewStatus::Ok) return st;
    total += primitives[k].triangle_count;
  }
  std::memset(pixels, 0, uint64_t(size) * size);
  const Tables tables = bird_tables(primitives, primitive_count);
  const std::vector<uint8_t> hidden = hidden_duplicates(primitives, primitive_count, total);
  detail::Workers workers(options.threads);
  // Bands of rows, a few per thread so that a crowded band does not hold the others up.
  // Each band sets every triangle up again (a few ns, against a per-triangle scratch that
  // would outgrow the bake's own outputs on a large mesh).
  const uint32_t bands = workers.threads() == 1 ? 1 : std::min<uint32_t>(size, workers.threads() * 4);
  workers.parallel_for(
      bands,
      [&](uint32_t b) {
        const int32_t row_begin = int32_t(uint64_t(size) * b / bands);
        const int32_t row_end = int32_t(uint64_t(size) * (b + 1) / bands);
        uint64_t first = total;
        for (uint32_t k = primitive_count; k-- > 0;) {
          first -= primitives[k].triangle_count;
          for (uint32_t t = primitives[k].triangle_count; t-- > 0;) {
            if (!hidden.empty() && hidden[first + t]) continue;
            const SetUp s = set_up(primitives[k], t, size, tables);
            if (s.x0 < s.x1 && s.y1 > row_begin && s.y0 < row_end) draw(s, row_begin, row_end, size, pixels);
          }
        }
      },
      1, 1);
  return PreviewStatus::Ok;
}

}  // namespace microbake::omm
