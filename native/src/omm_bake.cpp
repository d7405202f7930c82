// Opacity micromap baker (see microbake/omm.h and ../shared/spec/opacity.md).
//
// Per distinct (UV triangle, level): a depth-first walk of the bird-curve hierarchy. A
// node proven uniform (by the per-cell side maps, the box bound, the min/max pyramids or the
// exact test) fills its whole range of leaves (a subtree is a contiguous index range) with T
// or O; otherwise it splits, and at the target level the leaf is classified exactly from the
// alpha's minimum and maximum over the micro-triangle (omm_exact.h; the texture, its
// pyramid and cell maps: omm_texture.h). So the work follows the contour: uniform regions
// end high up. bake() runs in phases: check, distinct bakes, rasterize, output blocks,
// distinct blocks and layout, outputs.

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <new>
#include <unordered_map>
#include <vector>

#include "microbake/omm.h"
#include "microbake/pages.h"
#include "omm_exact.h"
#include "omm_texture.h"
#include "workers.h"

namespace microbake::omm {
namespace {

class TriangleBaker {
 public:
  TriangleBaker(const std::vector<Texture>& textures, const BakeOptions& opt) : tex_(textures), opt_(opt) {
    for (const Texture& t : textures) exact_.emplace_back(t, opt.filter, opt.compare, true);
  }

  // Bakes the level-L states of subtree `index` at `depth` (depth < L, or 0) of the triangle
  // with corners c into its leaves' bytes of `block` (4-state packing, 2 bits per state),
  // which must be zero.
  void bake(const UV c[3], uint32_t level, uint32_t depth, uint64_t index, uint8_t* block, uint64_t counts[4]) {
    level_ = level;
    block_ = block;
    counts_ = counts;
    UV a = c[0], b = c[1], cc = c[2];
    for (uint32_t d = depth; d-- > 0;) {  // the subtree's corners, digit by digit from the top
      const UV ab{0.5 * (a.u + b.u), 0.5 * (a.v + b.v)}, bc{0.5 * (b.u + cc.u), 0.5 * (b.v + cc.v)},
          ac{0.5 * (a.u + cc.u), 0.5 * (a.v + cc.v)};
      switch ((index >> (2 * d)) & 3) {
        case 0: b = ab, cc = ac; break;
        case 1: a = ac, b = bc, cc = ab; break;
        case 2: a = ab, cc = bc; break;
        default: a = bc, b = ac; break;
      }
    }
    node(point(a), point(b), point(cc), depth, index);
  }

 private:
  // A corner and the sides its samples fall on over the images: bit 0 opaque, bit 1
  // transparent (3: the images disagree, or a sample too close to the cutoff to tell).
  struct Pt {
    UV uv;
    uint32_t side;
  };

  // The side of alpha - cutoff with sign s (-1, 0, 1): true = opaque.
  bool opaque_sign(int s) const {
    const bool above = opt_.compare == Compare::Greater ? s > 0 : s >= 0;
    return above == opt_.opaque_above;
  }
  // The side of a value v in texture units against that texture's cutoff C.
  bool opaque(double v, double C) const { return opaque_sign(v > C ? 1 : v < C ? -1 : 0); }

  Pt point(UV p) const {
    uint32_t side = 0;
    for (size_t m = 0; m < tex_.size(); ++m) {
      const int s = exact_[m].side(texel_point(p, tex_[m]), p);
      side |= s == 2 ? 3u : opaque_sign(s) ? 1u : 2u;
    }
    return {p, side};
  }

  // The state implied by a range in one texture: T, O, or 2 for mixed.
  int classify(double lo, double hi, double C) const {
    const bool olo = opaque(lo, C), ohi = opaque(hi, C);  // opaque() is monotone in the value
    if (olo != ohi) return 2;
    return olo ? 1 : 0;
  }
  // Every texture must give the same state.
  static int combine(int s, int t) { return s < 0 ? t : s == t ? s : 2; }

  // The state a superset bound of the alpha over the triangle's footprint proves in one
  // texture; also reports the footprint's size in texels.
  int bound(UV a, UV b, UV c, const Texture& t, double& extent) const {
    const P2 pa = texel_point(a, t), pb = texel_point(b, t), pc = texel_point(c, t);
    const double x0 = std::min({pa.x, pb.x, pc.x}), x1 = std::max({pa.x, pb.x, pc.x});
    const double y0 = std::min({pa.y, pb.y, pc.y}), y1 = std::max({pa.y, pb.y, pc.y});
    extent = std::max({extent, x1 - x0, y1 - y0});
    double l = INFINITY, h = -INFINITY;
    if (opt_.filter == Filter::Linear)
      t.range(int64_t(ffloor(x0 - 0.5)), int64_t(ffloor(x1 - 0.5)) + 1, int64_t(ffloor(y0 - 0.5)),
              int64_t(ffloor(y1 - 0.5)) + 1, l, h);
    else
      t.range(int64_t(fceil(x0) - 1), int64_t(ffloor(x1)), int64_t(fceil(y0) - 1), int64_t(ffloor(y1)), l, h);
    return classify(l, h, t.cutoff());
  }

  // Bilinear: the state the cell maps (Texture::cell_side) prove over the triangle's cells of
  // the centre grid (those bound() reads the texels of, padded) in every texture: T or O; 2
  // when they show those texels on both sides, so bound() would say 2 too; 3 when they cannot
  // tell (outside the image, wide, under a texel wide, float texels on both sides or NaN, a
  // padded cell): then bound() decides. Also reports the footprint's size, as bound() does.
  int cells(UV a, UV b, UV c, double& extent) const {
    int s = -1;
    bool unknown = false;
    for (const Texture& t : tex_) {
      const P2 pa = texel_point(a, t), pb = texel_point(b, t), pc = texel_point(c, t);
      const double x0 = std::min(std::min(pa.x, pb.x), pc.x), x1 = std::max(std::max(pa.x, pb.x), pc.x);
      const double y0 = std::min(std::min(pa.y, pb.y), pc.y), y1 = std::max(std::max(pa.y, pb.y), pc.y);
      extent = std::max(extent, std::max(x1 - x0, y1 - y0));
      if (s == 2) continue;
      if (std::max(x1 - x0, y1 - y0) < 1.0) {  // under a texel: they rarely tell, bound() is as cheap
        unknown = true;
        continue;
      }
      constexpr double kFar = 1e15;  // (and NaN): no conversion to integers out of range
      if (!(x0 > -kFar && x1 < kFar && y0 > -kFar && y1 < kFar)) {
        unknown = true;
        continue;
      }
      // bound()'s cells, padded as the box bound is (a texel point may be rounded): a
      // superset; where the pad adds a cell, only a proof counts, else bound() decides
      const double pad = 1e-9 * (1.0 + std::abs(x0) + std::abs(x1) + std::abs(y0) + std::abs(y1));
      const double pi0 = ffloor(x0 - 0.5 - pad), pi1 = ffloor(x1 - 0.5 + pad);
      const double pj0 = ffloor(y0 - 0.5 - pad), pj1 = ffloor(y1 - 0.5 + pad);
      int k = t.cell_side(int64_t(pi0), int64_t(pi1), int64_t(pj0), int64_t(pj1));
      if (k == 2 &&
          (pi0 != ffloor(x0 - 0.5) || pi1 != ffloor(x1 - 0.5) || pj0 != ffloor(y0 - 0.5) || pj1 != ffloor(y1 - 0.5)))
        k = 3;
      if (k == 2 && !t.texels_u8()) k = 3;  // (a NaN float texel: bound() decides, as before)
      if (k == 3)
        unknown = true;
      else
        s = k == 2 ? 2 : combine(s, (k == 1) == opt_.opaque_above ? 1 : 0);
    }
    return s == 2 ? 2 : unknown ? 3 : s;
  }

  // The state the influencing texels prove (Exact::cover), over every texture.
  int cover(UV a, UV b, UV c) const {
    int s = -1;
    for (size_t m = 0; m < tex_.size(); ++m) {
      const int above = exact_[m].cover(texel_point(a, tex_[m]), texel_point(b, tex_[m]), texel_point(c, tex_[m]));
      s = combine(s, above == 2 ? 2 : (above == 1) == opt_.opaque_above ? 1 : 0);
      if (s == 2) return 2;
    }
    return s;
  }

  // The state the box bound (Exact::box) proves in every texture, or 2.
  int box(UV a, UV b, UV c) const {
    int s = -1;
    for (size_t m = 0; m < tex_.size(); ++m) {
      Acc acc;
      if (!exact_[m].box(texel_point(a, tex_[m]), texel_point(b, tex_[m]), texel_point(c, tex_[m]), acc)) return 2;
      s = combine(s, classify(acc.lo, acc.hi, tex_[m].cutoff()));
      if (s == 2) return 2;
    }
    return s;
  }

  int exact(UV a, UV b, UV c) {
    int s = -1;
    const UV uv[3] = {a, b, c};
    for (size_t m = 0; m < tex_.size(); ++m) {
      Acc acc;
      exact_[m].range(texel_point(a, tex_[m]), texel_point(b, tex_[m]), texel_point(c, tex_[m]), uv, acc);
      s = combine(s, acc.ambiguous ? 2 : classify(acc.lo, acc.hi, tex_[m].cutoff()));
      if (s == 2) return 2;
    }
    return s;
  }

  void fill(uint64_t first, uint64_t count, uint32_t state) {
    counts_[state] += count;
    if (count >= 4) {
      static constexpr uint8_t kPattern[4] = {0x00, 0x55, 0xAA, 0xFF};
      std::memset(block_ + first / 4, kPattern[state], count / 4);
      return;
    }
    for (uint64_t i = first; i < first + count; ++i) block_[i >> 2] |= uint8_t(state << (2 * (i & 3)));
  }

  // Exact tests at inner nodes pay off while the footprint is a few texels wide.
  static constexpr double kExactExtent = 8.0;

  void node(const Pt& a, const Pt& b, const Pt& c, uint32_t depth, uint64_t index) {
    const uint64_t leaves = uint64_t(1) << (2 * (level_ - depth));
    if ((a.side | b.side | c.side) != 3) {  // the corners agree: try to prove the node uniform
      // bilinear: first the cell maps, a few bit tests that end the nodes away from the
      // contour (exactly where bound() would, which they then stand in for); then, up to
      // kBoxCells cells, the box bound, which ends most of the rest (near a contour the
      // texels usually straddle the cutoff even where the surface does not). What they leave
      // goes the way it would without them (bound, cover, exact), so they only add known
      // states, all of them sound
      double extent = 0;
      int s = 3;
      if (opt_.filter == Filter::Linear) {
        s = cells(a.uv, b.uv, c.uv, extent);
        if (s < 2) return fill(index * leaves, leaves, uint32_t(s));
        const int sb = box(a.uv, b.uv, c.uv);
        if (sb != 2) return fill(index * leaves, leaves, uint32_t(sb));
      }
      if (s == 3) {  // the cell maps could not tell: the pyramid bound
        extent = 0;
        s = -1;
        for (const Texture& t : tex_) s = combine(s, bound(a.uv, b.uv, c.uv, t, extent));
      }
      // wide footprints: the pyramid walk over the texels that matter, cheaper than the
      // exact test there
      if (s == 2 && extent > kExactExtent) s = cover(a.uv, b.uv, c.uv);
      if (s == 2 && (depth == level_ || extent <= kExactExtent)) s = exact(a.uv, b.uv, c.uv);
      if (s != 2) return fill(index * leaves, leaves, uint32_t(s));
      if (depth == level_) return fill(index, 1, unknown(a, b, c));
    } else if (depth == level_) {
      return fill(index, 1, unknown(a, b, c));
    }
    auto mid = [&](const Pt& p, const Pt& q) { return point(UV{0.5 * (p.uv.u + q.uv.u), 0.5 * (p.uv.v + q.uv.v)}); };
    const Pt ab = mid(a, b), bc = mid(b, c), ac = mid(a, c);
    // bird-curve children: (w, uw, vw), (vw, uv, uw), (uw, u, uv), (uv, vw, v)
    node(a, ab, ac, depth + 1, 4 * index);
    node(ac, bc, ab, depth + 1, 4 * index + 1);
    node(ab, b, bc, depth + 1, 4 * index + 2);
    node(bc, ac, c, depth + 1, 4 * index + 3);
  }

  uint32_t unknown(const Pt& a, const Pt& b, const Pt& c) const {
    switch (opt_.promotion) {
      case Promotion::ForceOpaque: return uint32_t(State::UnknownOpaque);
      case Promotion::ForceTransparent: return uint32_t(State::UnknownTransparent);
      case Promotion::Nearest: break;
    }
    // the unknown variant of the state at the centroid (in the first image; undecided: opaque)
    const UV m{(a.uv.u + b.uv.u + c.uv.u) / 3, (a.uv.v + b.uv.v + c.uv.v) / 3};
    const int s = exact_[0].side(texel_point(m, tex_[0]), m);
    return s == 2 || opaque_sign(s) ? uint32_t(State::UnknownOpaque) : uint32_t(State::UnknownTransparent);
  }

  const std::vector<Texture>& tex_;
  const BakeOptions& opt_;
  std::vector<Exact> exact_;
  uint32_t level_ = 0;
  uint8_t* block_ = nullptr;
  uint64_t* counts_ = nullptr;
};

// A zero-filled byte buffer from allocate_pages (populated, huge pages where available).
class PageBuffer {
 public:
  explicit PageBuffer(uint64_t bytes) : bytes_(std::max<uint64_t>(1, bytes)) {
    data_ = static_cast<uint8_t*>(allocate_pages(bytes_));
    if (!data_) throw std::bad_alloc();
  }
  PageBuffer(const PageBuffer&) = delete;
  PageBuffer& operator=(const PageBuffer&) = delete;
  ~PageBuffer() { release_pages(data_, bytes_); }
  uint8_t* data() { return data_; }
  const uint8_t* data() const { return data_; }

 private:
  uint64_t bytes_;
  uint8_t* data_;
};

uint64_t hash_bytes(const uint8_t* p, size_t n) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a, 8 bytes at a time
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    uint64_t w;
    std::memcpy(&w, p + i, 8);
    h = (h ^ w) * 1099511628211ull;
    h ^= h >> 29;
  }
  for (; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

// ---- bake(), phase by phase: check, distinct bakes (measure), rasterize, blocks, distinct
// blocks (compact), layout and outputs ----------------------------------------------------

BakeStatus check_input(const BakeInput& in) {
  for (uint32_t t = 0; t < in.triangle_count; ++t)
    if (in.levels[t] > kMaxLevel) return BakeStatus::BadLevel;
  for (uint64_t i = 0; i < uint64_t(in.triangle_count) * 3; ++i)
    if (in.indices[i] >= in.vertex_count) return BakeStatus::BadIndex;
  if (in.image_count == 0) return BakeStatus::BadImage;
  for (uint32_t m = 0; m < in.image_count; ++m)
    if (!in.images[m].width || !in.images[m].height || !in.images[m].alpha == !in.images[m].alpha_u8)
      return BakeStatus::BadImage;
  return BakeStatus::Ok;
}

// The distinct bakes of a call: (UV triangle, level) pairs, with their 4-state scratch
// blocks laid out one after another.
struct Bakes {
  std::vector<uint32_t> of_triangle;  // per triangle: its bake, or UINT32_MAX (non-finite UVs)
  std::vector<uint32_t> triangle;     // per bake: its first triangle
  std::vector<uint64_t> start;        // per bake + 1: offset of its scratch block
  uint32_t nonfinite = 0;             // triangles with NaN / Inf UVs
  uint32_t count() const { return uint32_t(triangle.size()); }
  uint32_t level(const BakeInput& in, uint32_t b) const { return in.levels[triangle[b]]; }
};

// Measure: bit-identical UVs (in index order) and level are one bake (with `dedup`), in
// first-use order; and the scratch each needs.
Bakes distinct_bakes(const BakeInput& in, bool dedup) {
  struct Key {
    uint32_t bits[6];
    uint8_t level;
    bool operator==(const Key& o) const { return level == o.level && std::memcmp(bits, o.bits, sizeof bits) == 0; }
  };
  struct KeyHash {
    size_t operator()(const Key& k) const {
      return size_t(hash_bytes(reinterpret_cast<const uint8_t*>(k.bits), sizeof k.bits) ^ k.level);
    }
  };
  const uint32_t T = in.triangle_count;
  Bakes bakes;
  bakes.of_triangle.assign(T, UINT32_MAX);
  std::unordered_map<Key, uint32_t, KeyHash> seen;
  for (uint32_t t = 0; t < T; ++t) {
    Key k{};
    bool finite = true;
    for (int c = 0; c < 3; ++c)
      for (int d = 0; d < 2; ++d) {
        const float x = in.uvs[2 * size_t(in.indices[3 * t + c]) + d];
        finite &= std::isfinite(x);
        std::memcpy(&k.bits[2 * c + d], &x, 4);
      }
    k.level = in.levels[t];
    if (!finite) {
      ++bakes.nonfinite;
      continue;
    }
    if (!dedup) {
      bakes.of_triangle[t] = uint32_t(bakes.triangle.size());
      bakes.triangle.push_back(t);
      continue;
    }
    const auto [it, fresh] = seen.emplace(k, uint32_t(bakes.triangle.size()));
    if (fresh) bakes.triangle.push_back(t);
    bakes.of_triangle[t] = it->second;
  }
  const uint32_t B = bakes.count();
  bakes.start.assign(B + 1, 0);
  for (uint32_t b = 0; b < B; ++b)
    bakes.start[b + 1] = bakes.start[b] + block_bytes(Format::FourState, bakes.level(in, b));
  return bakes;
}

// Rasterize: every bake's states into its 4-state scratch block (zero-filled), over the
// threads. Tasks are whole bakes when there are plenty, else subtrees of up to three levels
// down (so a few large triangles still spread over the threads); each writes only its own
// leaves. Returns the per-bake state counts; false when canceled.
bool rasterize(const BakeInput& in, const BakeOptions& opt, const BakeOutput& out, const std::vector<Texture>& textures,
               const Bakes& bakes, detail::Workers& workers, uint8_t* scratch,
               std::vector<std::array<uint64_t, 4>>& bake_counts) {
  const auto canceled = [&opt] {
    return opt.cancel && std::atomic_ref<uint32_t>(*const_cast<uint32_t*>(opt.cancel)).load(std::memory_order_relaxed);
  };
  struct Task {
    uint32_t bake, depth;
    uint64_t index;
  };
  const uint32_t B = bakes.count();
  std::vector<Task> tasks;
  const bool split = opt.threads > 1 && uint64_t(B) < uint64_t(opt.threads) * 64;
  for (uint32_t b = 0; b < B; ++b) {
    const uint32_t lv = bakes.level(in, b);
    const uint32_t depth = split && lv >= 2 ? std::min<uint32_t>(3, lv - 1) : 0;
    for (uint64_t n = 0; n < (uint64_t(1) << (2 * depth)); ++n) tasks.push_back({b, depth, n});
  }
  std::vector<std::array<uint64_t, 4>> counts(tasks.size(), {0, 0, 0, 0});
  if (out.progress) {
    uint64_t total = 0;
    for (uint32_t b = 0; b < B; ++b) total += uint64_t(1) << (2 * bakes.level(in, b));
    std::atomic_ref<uint64_t>(out.progress[0]).store(0, std::memory_order_relaxed);
    std::atomic_ref<uint64_t>(out.progress[1]).store(total, std::memory_order_relaxed);
  }
  workers.parallel_for(
      uint32_t(tasks.size()),
      [&](uint32_t k) {
        if (canceled()) return;  // the rest of the loop is skipped; reported below
        const Task& task = tasks[k];
        const uint32_t t = bakes.triangle[task.bake];
        UV c[3];
        for (int i = 0; i < 3; ++i)
          c[i] = {in.uvs[2 * size_t(in.indices[3 * t + i])], in.uvs[2 * size_t(in.indices[3 * t + i]) + 1]};
        TriangleBaker(textures, opt)
            .bake(c, in.levels[t], task.depth, task.index, scratch + bakes.start[task.bake], counts[k].data());
        if (out.progress)
          std::atomic_ref<uint64_t>(*out.progress)
              .fetch_add(counts[k][0] + counts[k][1] + counts[k][2] + counts[k][3], std::memory_order_relaxed);
      },
      1, 1);  // one task at a time: their costs differ by orders of magnitude
  if (canceled()) return false;
  bake_counts.assign(B, {0, 0, 0, 0});
  for (size_t k = 0; k < tasks.size(); ++k)
    for (int i = 0; i < 4; ++i) bake_counts[tasks[k].bake][i] += counts[k][i];
  return true;
}

// Per bake, its block in the output format: the 4-state scratch itself, or 2-state blocks
// packed into their own buffer; a special index for a uniform one; and a hash where another
// block of the same level could be equal.
struct Blocks {
  std::vector<uint64_t> start;  // per bake + 1: offset in `data`
  const uint8_t* data = nullptr;
  std::unique_ptr<PageBuffer> packed;  // 2-state blocks
  std::vector<int32_t> special;        // per bake: < 0 special index, or 0
  std::vector<uint64_t> hash;          // per bake (0 where not needed)
};

Blocks output_blocks(const BakeInput& in, const BakeOptions& opt, const Bakes& bakes, const uint8_t* scratch,
                     const std::vector<std::array<uint64_t, 4>>& bake_counts, detail::Workers& workers) {
  const uint32_t B = bakes.count();
  const bool two = opt.format == Format::TwoState;
  Blocks blocks;
  blocks.special.assign(B, 0);
  blocks.hash.assign(B, 0);
  blocks.start.assign(B + 1, 0);
  for (uint32_t b = 0; b < B; ++b) blocks.start[b + 1] = blocks.start[b] + block_bytes(opt.format, bakes.level(in, b));
  blocks.packed = std::make_unique<PageBuffer>(two ? blocks.start[B] : 0);
  uint8_t* const packed = blocks.packed->data();
  blocks.data = two ? packed : scratch;
  static constexpr auto kLow = [] {  // bit 0 of each 2-bit state of a byte -> 4 bits
    std::array<uint8_t, 256> t{};
    for (uint32_t v = 0; v < 256; ++v) t[v] = uint8_t((v & 1) | ((v >> 1) & 2) | ((v >> 2) & 4) | ((v >> 3) & 8));
    return t;
  }();
  workers.parallel_for(B, [&](uint32_t b) {
    const uint64_t n = uint64_t(1) << (2 * bakes.level(in, b));
    const uint8_t* src = scratch + bakes.start[b];
    const uint64_t len = blocks.start[b + 1] - blocks.start[b];
    uint32_t first = src[0] & 3;
    bool uniform = true;
    if (two) {
      uint8_t* dst = packed + blocks.start[b];
      if (n >= 8) {
        for (uint64_t j = 0; j < len; ++j) dst[j] = uint8_t(kLow[src[2 * j]] | (kLow[src[2 * j + 1]] << 4));
        const uint8_t all = (first & 1) ? 0xFF : 0x00;
        uint32_t differ = 0;
        for (uint64_t j = 0; j < len; ++j) differ |= uint32_t(dst[j] != all);
        uniform = differ == 0;
      } else {
        const uint8_t mask = uint8_t((1u << n) - 1);
        dst[0] = uint8_t(kLow[src[0]] & mask);
        uniform = dst[0] == 0 || dst[0] == mask;
      }
      first &= 1;
      if (uniform && opt.special_indices) blocks.special[b] = first ? kFullyOpaque : kFullyTransparent;
    } else {
      uniform = bake_counts[b][first] == n;  // the bake counted its states
      if (uniform && opt.special_indices) blocks.special[b] = -int32_t(first) - 1;
    }
  });
  if (opt.dedup) {
    std::array<uint32_t, kMaxLevel + 1> per_level{};
    for (uint32_t b = 0; b < B; ++b) per_level[bakes.level(in, b)] += blocks.special[b] == 0;
    workers.parallel_for(B, [&](uint32_t b) {
      const uint32_t lv = bakes.level(in, b);
      if (!blocks.special[b] && per_level[lv] > 1)
        blocks.hash[b] = hash_bytes(blocks.data + blocks.start[b], blocks.start[b + 1] - blocks.start[b]) * 31 + lv;
    });
  }
  return blocks;
}

// The OMMs of a call: distinct blocks in first-use order over the triangles, and their
// layout (larger blocks first, stable, so every offset is a multiple of its block's size).
struct Omms {
  std::vector<uint32_t> of_bake;  // per bake: its OMM, or UINT32_MAX (special index)
  std::vector<uint32_t> bake;     // per OMM: the bake holding its bytes
  std::vector<uint32_t> order;    // per layout position: the OMM there
  std::vector<uint32_t> slot;     // per OMM: its layout position
  std::vector<uint64_t> place;    // per layout position + 1: offset in the array
  uint32_t count() const { return uint32_t(bake.size()); }
};

// Compact: identical blocks (byte comparison, with `dedup`) share an OMM; then the layout.
Omms distinct_blocks(const BakeInput& in, const BakeOptions& opt, const Bakes& bakes, const Blocks& blocks) {
  Omms omms;
  omms.of_bake.assign(bakes.count(), UINT32_MAX);
  std::unordered_map<uint64_t, std::vector<uint32_t>> by_hash;
  for (uint32_t t = 0; t < in.triangle_count; ++t) {
    const uint32_t b = bakes.of_triangle[t];
    if (b == UINT32_MAX || blocks.special[b] || omms.of_bake[b] != UINT32_MAX) continue;
    const uint8_t* p = blocks.data + blocks.start[b];
    const size_t len = blocks.start[b + 1] - blocks.start[b];
    const uint32_t lv = bakes.level(in, b);
    uint32_t found = UINT32_MAX;
    if (opt.dedup) {
      auto& bucket = by_hash[blocks.hash[b]];
      for (const uint32_t o : bucket) {
        const uint32_t ob = omms.bake[o];
        if (bakes.level(in, ob) == lv && std::memcmp(blocks.data + blocks.start[ob], p, len) == 0) {
          found = o;
          break;
        }
      }
      if (found == UINT32_MAX) bucket.push_back(omms.count());
    }
    if (found == UINT32_MAX) {
      found = omms.count();
      omms.bake.push_back(b);
    }
    omms.of_bake[b] = found;
  }
  const uint32_t O = omms.count();
  omms.order.resize(O);
  for (uint32_t o = 0; o < O; ++o) omms.order[o] = o;
  std::stable_sort(omms.order.begin(), omms.order.end(), [&](uint32_t x, uint32_t y) {
    return bakes.level(in, omms.bake[x]) > bakes.level(in, omms.bake[y]);
  });
  omms.slot.resize(O);
  omms.place.assign(O + 1, 0);
  for (uint32_t k = 0; k < O; ++k) {
    const uint32_t b = omms.bake[omms.order[k]];
    omms.slot[omms.order[k]] = k;
    omms.place[k + 1] = omms.place[k] + (blocks.start[b + 1] - blocks.start[b]);
  }
  return omms;
}

// The outputs: array data (copied in pieces of at most 1 MiB, so a few large blocks spread
// over the threads too), descriptors, per-triangle indices and the state counts.
void write_outputs(const BakeInput& in, const BakeOptions& opt, const BakeOutput& out, const Bakes& bakes,
                   const Blocks& blocks, const Omms& omms, const std::vector<std::array<uint64_t, 4>>& bake_counts,
                   detail::Workers& workers, BakeResult& r) {
  const uint32_t O = omms.count();
  constexpr uint64_t kPiece = uint64_t(1) << 20;
  std::vector<std::pair<uint32_t, uint64_t>> pieces;  // (layout position, offset in the block)
  for (uint32_t k = 0; k < O; ++k)
    for (uint64_t at = 0; at < omms.place[k + 1] - omms.place[k]; at += kPiece) pieces.emplace_back(k, at);
  workers.parallel_for(uint32_t(pieces.size()), [&](uint32_t i) {
    const auto [k, at] = pieces[i];
    const uint32_t b = omms.bake[omms.order[k]];
    std::memcpy(out.array + omms.place[k] + at, blocks.data + blocks.start[b] + at,
                std::min(kPiece, omms.place[k + 1] - omms.place[k] - at));
  });
  workers.parallel_for(O, [&](uint32_t k) {
    const uint32_t b = omms.bake[omms.order[k]];
    const uint32_t off32 = uint32_t(omms.place[k]);
    const uint16_t lv = bakes.level(in, b), fmt = uint16_t(opt.format);
    std::memcpy(out.descriptors + 8 * size_t(k), &off32, 4);
    std::memcpy(out.descriptors + 8 * size_t(k) + 4, &lv, 2);
    std::memcpy(out.descriptors + 8 * size_t(k) + 6, &fmt, 2);
  });
  for (uint32_t t = 0; t < in.triangle_count; ++t) {
    const uint32_t b = bakes.of_triangle[t];
    if (b == UINT32_MAX) {
      out.indices[t] = kFullyUnknownOpaque;
      r.states[3] += uint64_t(1) << (2 * in.levels[t]);
      continue;
    }
    out.indices[t] = blocks.special[b] ? blocks.special[b] : int32_t(omms.slot[omms.of_bake[b]]);
    for (int s = 0; s < 4; ++s) r.states[s] += bake_counts[b][s];
  }
  r.array_size = omms.place[O];
  r.omm_count = O;
}

}  // namespace

uint64_t array_bound(const uint8_t* levels, uint32_t triangle_count, Format format) {
  uint64_t total = 0;
  for (uint32_t t = 0; t < triangle_count; ++t) total += block_bytes(format, std::min<uint32_t>(levels[t], kMaxLevel));
  return total;
}

void alpha_ranges(uint32_t count, const double* uv, const Image* images, uint32_t image_count,
                  const BakeOptions& options, double* min_alpha, double* max_alpha) {
  std::vector<Texture> textures;
  textures.reserve(image_count);
  for (uint32_t m = 0; m < image_count; ++m) textures.emplace_back(images[m], options);
  for (uint32_t k = 0; k < count; ++k) {
    double lo = INFINITY, hi = -INFINITY;
    for (const Texture& t : textures) {
      const UV c[3] = {{uv[6 * k], uv[6 * k + 1]}, {uv[6 * k + 2], uv[6 * k + 3]}, {uv[6 * k + 4], uv[6 * k + 5]}};
      Acc acc;
      Exact(t, options.filter, options.compare, false)
          .range(texel_point(c[0], t), texel_point(c[1], t), texel_point(c[2], t), c, acc);
      // back to alpha: a correctly rounded quotient, so a tie (exactly 255 * cutoff) is
      // exactly the cutoff
      lo = std::min(lo, acc.lo / t.scale()), hi = std::max(hi, acc.hi / t.scale());
    }
    min_alpha[k] = lo;
    max_alpha[k] = hi;
  }
}

BakeResult bake(const BakeInput& in, const BakeOptions& opt, const BakeOutput& out) {
  BakeResult r;
  if ((r.status = check_input(in)) != BakeStatus::Ok) return r;
  detail::Workers workers(opt.threads);
  std::vector<Texture> textures;
  textures.reserve(in.image_count);
  for (uint32_t m = 0; m < in.image_count; ++m) textures.emplace_back(in.images[m], opt);
  const Bakes bakes = distinct_bakes(in, opt.dedup);
  r.nonfinite_triangles = bakes.nonfinite;
  r.bakes = bakes.count();
  PageBuffer scratch(bakes.start.back());
  std::vector<std::array<uint64_t, 4>> bake_counts;
  if (!rasterize(in, opt, out, textures, bakes, workers, scratch.data(), bake_counts))
    return r.status = BakeStatus::Canceled, r;
  const Blocks blocks = output_blocks(in, opt, bakes, scratch.data(), bake_counts, workers);
  const Omms omms = distinct_blocks(in, opt, bakes, blocks);
  const uint64_t size = omms.place.back();
  if (size > out.array_capacity || size > UINT32_MAX) {
    r.status = BakeStatus::BufferTooSmall;
    r.array_size = size;
    return r;
  }
  write_outputs(in, opt, out, bakes, blocks, omms, bake_counts, workers, r);
  return r;
}

}  // namespace microbake::omm
