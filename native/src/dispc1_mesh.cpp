// DispC1 mesh compressor and decompressor: per-triangle format choice under a quality gate,
// watertight across shared edges, multi-threaded with output independent of the thread count.
//
// Order of work: levels low to high; within a level, formats from most to least compact. A
// pass encodes every pending triangle of the level with one format, in parallel, from the
// current inputs; then, sequentially in triangle order, it checks same-pass neighbours for
// edges that decoded differently (the later triangle is re-encoded against the earlier one's
// decoded edge), and copies every newly coded triangle's decoded edges into the inputs of its
// uncoded neighbours (all edge vertices at the same level, the even ones one level finer),
// marking them constrained: a later format is accepted only if it reproduces them exactly.
// Every step depends only on the inputs and the triangle order, never on thread timing.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <vector>

#include "dispc1_tables.h"
#include "microbake/pages.h"
#include "workers.h"

namespace microbake::dispc1 {
namespace {

// A scratch array from allocate_pages (large ones on populated huge pages, so the parallel
// loops that fill them take no page faults): zero-filled, or left as it is (Fill::None) when
// every element read is written first.
template <class T>
class BigArray {
 public:
  BigArray() = default;
  BigArray(const BigArray&) = delete;
  BigArray& operator=(const BigArray&) = delete;
  ~BigArray() { release_pages(data_, bytes_); }
  enum class Fill { Zero, None };
  void allocate(size_t count, Fill fill = Fill::Zero) {
    release_pages(data_, bytes_);
    data_ = nullptr;
    bytes_ = std::max<size_t>(1, count * sizeof(T));
    data_ = static_cast<T*>(allocate_pages(bytes_, fill == Fill::Zero));
    if (!data_) throw std::bad_alloc();
    size_ = count;
  }
  T* data() { return data_; }
  const T* data() const { return data_; }
  size_t size() const { return size_; }
  T& operator[](size_t i) { return data_[i]; }
  const T& operator[](size_t i) const { return data_[i]; }

 private:
  T* data_ = nullptr;
  size_t size_ = 0, bytes_ = 0;
};

// Bird indices of the N+1 vertices of edge e of a level-L triangle, from its first corner.
inline const uint16_t* edge_vertices(uint32_t level, uint32_t e) {
  return detail::kEdges[level].vertex[e];
}

struct Neighbour {
  uint32_t tri;        // the other triangle
  uint8_t edge;        // our edge
  uint8_t other_edge;  // its edge
  uint8_t reversed;    // its edge runs the other way
};

struct Formats {
  BlockFormat order[3];
  uint32_t count;
};

// Allowed formats for a level, fewest bytes first; on equal size the one with more bits
// per level (the lower block level) first. A sub-level block (block level above the
// triangle's) only where the triangle's own-level format (lvl3 for levels 0..3, lvl4 for 4) is
// not allowed: it never beats that format (same or more bytes, narrower fields, fewer shifts);
// and of two sub-level formats of equal size only the one with the wider fields.
Formats format_order(uint32_t level, uint32_t allowed) {
  Formats f{};
  const uint32_t own = level <= 3 ? 1u : level == 4 ? 2u : 3u;
  if (allowed & (1u << own)) {
    for (uint32_t b = own + 1; b <= 3; ++b) allowed &= ~(1u << b);
  } else if (level <= 3 && (allowed & 4u)) {
    allowed &= ~8u;  // lvl4 below level 4 has the wider corrections of the two
  }
  for (uint32_t b = 1; b <= 3; ++b)
    if (allowed & (1u << b)) f.order[f.count++] = BlockFormat(b);
  std::stable_sort(f.order, f.order + f.count, [level](BlockFormat a, BlockFormat b) {
    const uint32_t sa = triangle_bytes(a, level), sb = triangle_bytes(b, level);
    return sa != sb ? sa < sb : block_level(a) < block_level(b);
  });
  return f;
}

// Per-triangle loops that only copy or compare edges go parallel from this many triangles
// per thread.
constexpr uint32_t kCheapGrain = 512;

class MeshCompressor {
 public:
  MeshCompressor(const MeshInput& in, const CompressOptions& opt, const MeshOutput& out)
      : in_(in), opt_(opt), out_(out), t_(in.triangle_count), workers_(opt.threads) {}

  MeshResult run(uint32_t* conflicts, uint32_t conflict_capacity) {
    MeshResult r{};
    const uint32_t allowed = (opt_.formats & 0xE) ? (opt_.formats & 0xE) : 0xE;
    for (uint32_t t = 0; t < t_; ++t)
      if (in_.levels[t] > kMaxLevel) return r.status = MeshStatus::BadLevel, r;
    mse_limit_ = 2048.0 * 2048.0 / std::pow(10.0, double(opt_.min_psnr) / 10.0);
    // The vertex incidence needs only the indices: one thread builds it while the others
    // copy the values in; the neighbour table then goes by triangle, in parallel.
    allocate_values();
    dense_vertex_ids();
    const uint32_t pieces = workers_.threads() == 1 ? 1 : workers_.threads() * 8;
    std::atomic<bool> too_big{false};
    workers_.parallel_for(
        pieces + 1,
        [&](uint32_t i) {
          if (i == 0)
            build_incidence();
          else if (!load_values(uint32_t(uint64_t(t_) * (i - 1) / pieces), uint32_t(uint64_t(t_) * i / pieces)))
            too_big.store(true, std::memory_order_relaxed);
        },
        1, 1);
    if (too_big.load()) return r.status = MeshStatus::BadValue, r;
    build_adjacency();
    if (level_jumps_) {  // rare: collected in order for the message
      for (uint32_t t = 0; t < t_; ++t)
        for (const Neighbour& nb : neighbours(t))
          if (nb.tri > t && std::abs(int(in_.levels[t]) - int(in_.levels[nb.tri])) > 1) {
            if (r.conflict_count < conflict_capacity && conflicts) {
              conflicts[2 * r.conflict_count] = t;
              conflicts[2 * r.conflict_count + 1] = nb.tri;
            }
            ++r.conflict_count;
          }
      return r.status = MeshStatus::LevelJump, r;
    }
    unify_inputs();
    if (opt_.lossless_boundary) constrain_boundaries();

    coded_.assign(t_, 0);
    passing_.assign(t_, 0);
    edge_dec_.allocate(3 * size_t(t_) * kEdgeStride, BigArray<uint16_t>::Fill::None);  // written per attempt
    disagree_.assign(adj_.size(), 0);
    format_.assign(t_, 0);
    slot_.assign(t_, nullptr);
    // Decoded values straight into the caller's buffer when it has the same layout.
    direct_ = out_.decoded && in_.layout == Layout::BirdCurve && !in_.value_offsets;
    if (direct_) {
      dec_ = out_.decoded;
    } else {
      decoded_.allocate(work_.size(), BigArray<uint16_t>::Fill::None);  // written per attempt
      dec_ = decoded_.data();
    }

    for (uint32_t level = 0; level <= kMaxLevel; ++level) {
      std::vector<uint32_t> pending;
      for (uint32_t t = 0; t < t_; ++t)
        if (in_.levels[t] == level) pending.push_back(t);
      if (pending.empty()) continue;
      order_ = format_order(level, allowed);
      for (uint32_t k = 0; k < order_.count && !pending.empty(); ++k) {
        pending = pass(pending, order_.order[k], k + 1 == order_.count, r);
        if (canceled()) return r.status = MeshStatus::Canceled, r;
      }
    }
    return layout_output(r);
  }

 private:
  static constexpr size_t kEdgeStride = 33;  // edge vertices at level 5

  uint32_t level(uint32_t t) const { return in_.levels[t]; }

  // The caller asked to stop (polled per triangle encode and between passes).
  bool canceled() const {
    return opt_.cancel &&
           std::atomic_ref<uint32_t>(*const_cast<uint32_t*>(opt_.cancel)).load(std::memory_order_relaxed);
  }

  // The value arrays, by triangle (start_): filled by load_values.
  void allocate_values() {
    start_.resize(t_ + 1);
    uint64_t total = 0;
    for (uint32_t t = 0; t < t_; ++t) start_[t] = total, total += vertex_count(level(t));
    start_[t_] = total;
    work_.allocate(total, BigArray<uint16_t>::Fill::None);
    constrained_.allocate(total, BigArray<uint8_t>::Fill::None);
  }

  // Copies the inputs of triangles [first, last) into work_ (bird order) and clears their
  // constrained_ flags; false when a value exceeds UNORM11.
  bool load_values(uint32_t first, uint32_t last) {
    if (first < last) std::memset(constrained_.data() + start_[first], 0, start_[last] - start_[first]);
    uint16_t hi = 0;
    for (uint32_t t = first; t < last; ++t) {
      const uint32_t n = vertex_count(level(t));
      const uint16_t* src = in_.values + (in_.value_offsets ? in_.value_offsets[t] : start_[t]);
      uint16_t* dst = work_.data() + start_[t];
      if (in_.layout == Layout::BirdCurve) {
        for (uint32_t i = 0; i < n; ++i) dst[i] = src[i], hi = std::max(hi, src[i]);
      } else {
        const uint16_t* order = detail::kOrders[level(t)].bird_of_umajor;
        for (uint32_t i = 0; i < n; ++i) dst[order[i]] = src[i], hi = std::max(hi, src[i]);
      }
    }
    return hi <= 2047;
  }

  // Vertex ids as given when they are small (the usual case), else their ranks.
  void dense_vertex_ids() {
    const uint64_t corners = uint64_t(t_) * 3;
    uint32_t max_id = 0;
    for (uint64_t i = 0; i < corners; ++i) max_id = std::max(max_id, in_.indices[i]);
    if (uint64_t(max_id) < uint64_t(t_) * 8 + 1024) {
      ids_ = in_.indices;
      vertex_ids_ = corners ? max_id + 1 : 0;
      return;
    }
    std::vector<uint64_t> key(corners);
    for (uint64_t i = 0; i < corners; ++i) key[i] = uint64_t(in_.indices[i]) << 32 | uint32_t(i);
    std::sort(key.begin(), key.end());
    ranks_.resize(corners);
    uint32_t rank = 0;
    for (uint64_t i = 0; i < corners; ++i) {
      if (i && (key[i] >> 32) != (key[i - 1] >> 32)) ++rank;
      ranks_[uint32_t(key[i])] = rank;
    }
    ids_ = ranks_.data();
    vertex_ids_ = rank + 1;
  }

  // Per vertex, the triangles that use it, ascending (a counting sort), and its first corner
  // in work_ (whose value the other corners take: unify_inputs).
  void build_incidence() {
    inc_start_.assign(size_t(vertex_ids_) + 1, 0);
    auto each_vertex = [&](auto&& fn) {  // every distinct vertex of every triangle, in order
      for (uint32_t t = 0; t < t_; ++t) {
        const uint32_t* v = ids_ + 3 * size_t(t);
        fn(t, v[0], 0u);
        if (v[1] != v[0]) fn(t, v[1], 1u);
        if (v[2] != v[0] && v[2] != v[1]) fn(t, v[2], 2u);
      }
    };
    each_vertex([&](uint32_t, uint32_t v, uint32_t) { ++inc_start_[v + 1]; });
    for (size_t v = 0; v < vertex_ids_; ++v) inc_start_[v + 1] += inc_start_[v];
    inc_.resize(inc_start_[vertex_ids_]);
    corner_source_.resize(vertex_ids_);
    std::vector<uint32_t> fill(inc_start_.begin(), inc_start_.end() - 1);
    each_vertex([&](uint32_t t, uint32_t v, uint32_t c) {
      if (fill[v] == inc_start_[v]) corner_source_[v] = start_[t] + c;
      inc_[fill[v]++] = t;
    });
  }

  // The neighbours of t across each of its edges (taken in order of their vertex pair, then
  // edge index), each by triangle then edge; its boundary edges (used by no other half-edge);
  // whether an edge has more than two half-edges or a neighbour more than one level away.
  template <class Emit>
  void scan_edges(uint32_t t, Emit&& emit, bool& non_manifold, bool& jump) {
    const uint32_t* v = ids_ + 3 * size_t(t);
    uint64_t key[3];
    uint32_t order[3] = {0, 1, 2};
    for (uint32_t e = 0; e < 3; ++e) {
      const uint32_t a = v[e], b = v[(e + 1) % 3];
      key[e] = uint64_t(std::min(a, b)) << 32 | std::max(a, b);
    }
    std::sort(order, order + 3, [&](uint32_t x, uint32_t y) { return key[x] != key[y] ? key[x] < key[y] : x < y; });
    for (const uint32_t e : order) {
      const uint32_t a = v[e], b = v[(e + 1) % 3];
      if (a == b) continue;
      uint32_t half_edges = 0;
      for (uint32_t p = inc_start_[a]; p < inc_start_[a + 1]; ++p) {
        const uint32_t u = inc_[p];
        const uint32_t* w = ids_ + 3 * size_t(u);
        if (w[0] != b && w[1] != b && w[2] != b) continue;
        for (uint32_t f = 0; f < 3; ++f) {
          const uint32_t x = w[f], y = w[(f + 1) % 3];
          if (x == y || !((x == a && y == b) || (x == b && y == a))) continue;
          ++half_edges;
          if (u == t) continue;
          emit(Neighbour{u, uint8_t(e), uint8_t(f), uint8_t(x != a)});
          jump |= std::abs(int(level(t)) - int(level(u))) > 1;
        }
      }
      boundary_[3 * size_t(t) + e] = half_edges == 1;
      non_manifold |= half_edges > 2;
    }
  }

  void build_adjacency() {
    boundary_.assign(size_t(t_) * 3, 0);
    adj_start_.assign(size_t(t_) + 1, 0);
    std::vector<uint8_t> flags(t_, 0);  // per triangle: 1 non-manifold edge, 2 level jump
    auto scan = [&](uint32_t t, auto&& emit) {
      bool non_manifold = false, jump = false;
      scan_edges(t, emit, non_manifold, jump);
      flags[t] = uint8_t(non_manifold | jump << 1);
    };
    // One scan keeps up to three neighbours per triangle (all of them on a manifold mesh);
    // only when a triangle has more does a second scan fill the table.
    std::vector<Neighbour> first(size_t(t_) * 3);
    workers_.parallel_for(
        t_,
        [&](uint32_t t) {
          uint32_t n = 0;
          scan(t, [&](const Neighbour& nb) {
            if (n < 3) first[3 * size_t(t) + n] = nb;
            ++n;
          });
          adj_start_[t + 1] = n;
        },
        kCheapGrain / 4);
    uint8_t any = 0;
    uint32_t most = 0;
    for (uint32_t t = 0; t < t_; ++t) {
      any |= flags[t];
      most = std::max(most, adj_start_[t + 1]);
      adj_start_[t + 1] += adj_start_[t];
    }
    adj_.resize(adj_start_[t_]);
    workers_.parallel_for(
        t_,
        [&](uint32_t t) {
          Neighbour* out = adj_.data() + adj_start_[t];
          if (most <= 3)
            std::copy_n(first.data() + 3 * size_t(t), adj_start_[t + 1] - adj_start_[t], out);
          else
            scan(t, [&](const Neighbour& nb) { *out++ = nb; });
        },
        kCheapGrain / 4);
    manifold_ = !(any & 1);
    level_jumps_ = any & 2;
  }

  struct NeighbourRange {
    const Neighbour* first;
    const Neighbour* last;
    const Neighbour* begin() const { return first; }
    const Neighbour* end() const { return last; }
  };
  NeighbourRange neighbours(uint32_t t) const { return {adj_.data() + adj_start_[t], adj_.data() + adj_start_[t + 1]}; }

  // Copies edge values of t (from `src`) into neighbour nb's work values; marks them constrained.
  // Same level: every edge vertex; nb one level finer: its even edge vertices.
  void copy_edge(uint32_t t, const Neighbour& nb, const uint16_t* src, bool constrain, bool skip_corners = false) {
    const uint32_t lt = level(t), ln = level(nb.tri);
    if (ln != lt && ln != lt + 1) return;
    const uint16_t* mine = edge_vertices(lt, nb.edge);
    const uint16_t* theirs = edge_vertices(ln, nb.other_edge);
    const uint32_t n = 1u << lt, scale = ln - lt, nn = 1u << ln;
    for (uint32_t i = skip_corners; i <= n - skip_corners; ++i) {
      const uint32_t j = nb.reversed ? nn - (i << scale) : (i << scale);
      const uint64_t dst = start_[nb.tri] + theirs[j];
      work_[dst] = src[start_[t] + mine[i]];
      if (constrain) constrained_[dst] = 1;
    }
  }

  // Before coding: one value per shared vertex (the lower triangle's, the coarser one's on
  // edges between levels), corners included, so neighbours start from equal inputs.
  void unify_inputs() {
    // corners: the value of the first triangle that uses the mesh vertex; the sources never
    // change, so the triangles gather in parallel
    workers_.parallel_for(
        t_,
        [&](uint32_t t) {
          for (uint32_t c = 0; c < 3; ++c) {
            const uint64_t f = corner_source_[ids_[3 * size_t(t) + c]];
            if (f != start_[t] + c) work_[start_[t] + c] = work_[f];
          }
        },
        kCheapGrain);
    // Edges: on a manifold mesh every edge has one source and is written once, and the
    // corners are already equal, so the triangles go in parallel (corners skipped). An edge
    // with more than two triangles makes the copies order-dependent: then in order.
    auto edges_of = [&](uint32_t t) {
      for (const Neighbour& nb : neighbours(t))
        if ((level(nb.tri) == level(t) && nb.tri > t) || level(nb.tri) == level(t) + 1)
          copy_edge(t, nb, work_.data(), false, manifold_);
    };
    if (manifold_) {
      workers_.parallel_for(t_, edges_of, kCheapGrain);
    } else {
      for (uint32_t t = 0; t < t_; ++t) edges_of(t);
    }
  }

  void constrain_boundaries() {
    for (uint32_t t = 0; t < t_; ++t)
      for (uint32_t e = 0; e < 3; ++e)
        if (boundary_[3 * t + e]) {
          const uint16_t* ev = edge_vertices(level(t), e);
          // 1: every edge vertex; 2: the even ones only (NVIDIA's requireLosslessMeshEdges)
          const uint32_t step = opt_.lossless_boundary == 2 ? 2 : 1;
          for (uint32_t i = 0; i <= (1u << level(t)); i += step) constrained_[start_[t] + ev[i]] = 1;
        }
  }

  // Encodes t with f into its scratch bytes and decoded_; true when the constrained
  // vertices decode exactly. *reference (optional): what is known of the reference rule's
  // encoding (detail::encode_bird_triangle).
  bool try_format_constraints(uint32_t t, BlockFormat f, uint64_t budget = UINT64_MAX,
                              detail::ReferenceResult* reference = nullptr, Strategy strategy = Strategy::Optimized) {
    const uint32_t lv = level(t);
    const uint16_t* w = work_.data() + start_[t];
    uint16_t* dec = dec_ + start_[t];
    bool aborted = false;
    if (opt_.strategy == Strategy::Reference) strategy = Strategy::Reference;
    detail::encode_bird_triangle(f, lv, w, strategy, budget, slot_[t], dec, &aborted, reference);
    if (aborted) return false;
    uint16_t lo = 2047, hi = 0;
    for (uint32_t i = 0; i < vertex_count(lv); ++i) {
      lo = std::min(lo, dec[i]);
      hi = std::max(hi, dec[i]);
    }
    // the last attempt on a triangle is the one it keeps, so its min/max are the output's
    out_.min_max[2 * t] = lo;
    out_.min_max[2 * t + 1] = hi;
    // and its decoded edges, side by side, for the clash test (edges_agree)
    for (uint32_t e = 0; e < 3; ++e) {
      const uint16_t* ev = edge_vertices(lv, e);
      uint16_t* copy = edge_dec_.data() + (3 * size_t(t) + e) * kEdgeStride;
      for (uint32_t i = 0; i <= (1u << lv); ++i) copy[i] = dec[ev[i]];
    }
    return constraints_hold(t, dec);
  }

  // The constrained vertices of t decode exactly in `dec`.
  bool constraints_hold(uint32_t t, const uint16_t* dec) const {
    const uint16_t* w = work_.data() + start_[t];
    const uint8_t* con = constrained_.data() + start_[t];
    uint32_t missed = 0;  // no early exit: the loop vectorizes
    for (uint32_t i = 0; i < vertex_count(level(t)); ++i) missed |= con[i] & uint32_t(dec[i] != w[i]);
    return missed == 0;
  }

  // ... and the quality gate holds. A block whose squared error passes what the gate could
  // accept (2 x limit per vertex with the doubled weights, or max_error^2 per vertex) stops
  // encoding early.
  //
  // The optimized strategy takes a format exactly when the reference rule's encoding passes,
  // i.e. when NVIDIA's rule would take it, and keeps the better of the two encodings that
  // passes: the formats (and bytes) are the ones NVIDIA's rule chooses, the error lower.
  // Letting the better encoding alone pass a more compact format saved a few bytes at a large
  // cost: a triangle just inside the gate hands its error to neighbours that would have been
  // near lossless (docs/benchmarks.md, "Mixed levels").
  bool try_format(uint32_t t, BlockFormat f) {
    if (canceled()) return false;  // the pass ends at once; run() reports Canceled
    const uint32_t per_block = vertex_count(std::min(level(t), block_level(f)));
    uint64_t budget = UINT64_MAX;
    if (opt_.max_error >= 0)
      budget = uint64_t(opt_.max_error) * uint64_t(opt_.max_error) * per_block;
    else if (opt_.min_psnr > 0)
      budget = uint64_t(std::ceil(mse_limit_ * 2.0 * per_block));
    uint16_t ref_dec[detail::kMaxBlockValues];
    detail::ReferenceResult ref{ref_dec, true, false, false, 0};
    const bool ok = try_format_constraints(t, f, budget, &ref) && gate(t, f, dec_ + start_[t]);
    if (opt_.strategy == Strategy::Reference || ref.same) return ok;
    if (ref.over) return false;
    if (!ref.done) {  // the reference's outcome unknown (the encoder reports it whenever it keeps another)
      if (!(try_format_constraints(t, f, budget, nullptr, Strategy::Reference) && gate(t, f, dec_ + start_[t])))
        return false;
      if (ok) try_format_constraints(t, f, budget);  // ours again (deterministic: it passes as before)
      return true;
    }
    if (!(constraints_hold(t, ref_dec) && (surely_passes(t, f, ref.sse) || gate(t, f, ref_dec)))) return false;
    // the reference passes: ours if it passes too, else the reference's
    return ok || try_format_constraints(t, f, budget, nullptr, Strategy::Reference);
  }

  // The PSNR gate of a one-block triangle holds for any encoding with this squared error and
  // no error at the constrained vertices: num <= 2 sse, and den counts every other vertex.
  bool surely_passes(uint32_t t, BlockFormat f, uint64_t sse) const {
    const uint32_t lv = level(t);
    if (opt_.max_error >= 0 || !(opt_.min_psnr > 0) || lv > block_level(f)) return false;
    const uint32_t n = vertex_count(lv);
    const uint8_t* con = constrained_.data() + start_[t];
    const uint8_t* on_edge = detail::kEdges[lv].on_edge;
    uint32_t den = 0;  // branch-free, so it vectorizes
    for (uint32_t b = 0; b < n; ++b) den += (2u - on_edge[b]) * (1u - con[b]);
    return 2.0 * double(sse) <= mse_limit_ * double(den);
  }

  // The quality gate on this triangle's own choices: constrained vertices (whose values its
  // neighbours fixed, and which must decode exactly) do not count.
  bool gate(uint32_t t, BlockFormat f, const uint16_t* dec) const {
    const uint32_t lv = level(t), n = vertex_count(lv);
    const uint16_t* ref = work_.data() + start_[t];  // the input after shared vertices were unified
    const uint8_t* con = constrained_.data() + start_[t];
    if (opt_.max_error >= 0) {
      for (uint32_t i = 0; i < n; ++i)
        if (!con[i] && std::abs(int(ref[i]) - int(dec[i])) > opt_.max_error) return false;
      return true;
    }
    if (!(opt_.min_psnr > 0)) return true;
    const double limit = mse_limit_;
    const detail::FormatCode& fc = detail::format_code(f);
    // weights doubled to stay integral: interior 2, block edge 1, constrained 0
    auto block_ok = [&](const uint16_t* map, uint32_t count) {
      int64_t num = 0, den = 0;
      for (uint32_t i = 0; i < count; ++i) {
        const uint32_t b = map[i];
        const int64_t wgt = con[b] ? 0 : fc.v[i].edge ? 1 : 2, d = int64_t(ref[b]) - int64_t(dec[b]);
        num += wgt * d * d;
        den += wgt;
      }
      return double(num) <= limit * double(den);
    };
    if (lv <= fc.level) {  // one block: its boundary at level lv is the base triangle's
      const uint8_t* on_edge = detail::kEdges[lv].on_edge;
      int64_t num = 0, den = 0;
      for (uint32_t b = 0; b < n; ++b) {  // branch-free, so it vectorizes
        const uint32_t wgt = (2u - on_edge[b]) * (1u - con[b]);
        const int32_t d = int32_t(ref[b]) - int32_t(dec[b]);
        num += int64_t(wgt * uint32_t(d * d));
        den += wgt;
      }
      return double(num) <= limit * double(den);
    }
    const detail::SplitMap& m = *detail::split_map(lv, fc.level);
    for (uint32_t k = 0; k < m.blocks; ++k)
      if (!block_ok(m.base[k], m.per_block)) return false;
    return true;
  }

  void commit(uint32_t t, BlockFormat f) {
    coded_[t] = 1;
    format_[t] = uint8_t(f);
  }

  void propagate(uint32_t t) {
    for (const Neighbour& nb : neighbours(t))
      if (!coded_[nb.tri]) copy_edge(t, nb, dec_, true);
  }

  // Same-level neighbours: from the edge copies of their latest attempts.
  bool edges_agree(uint32_t t, const Neighbour& nb) const {
    const uint16_t* mine = edge_dec_.data() + (3 * size_t(t) + nb.edge) * kEdgeStride;
    const uint16_t* theirs = edge_dec_.data() + (3 * size_t(nb.tri) + nb.other_edge) * kEdgeStride;
    const uint32_t n = 1u << level(t);
    uint32_t differ = 0;
    for (uint32_t i = 0; i <= n; ++i) differ |= mine[i] ^ theirs[nb.reversed ? n - i : i];
    return differ == 0;
  }

  std::vector<uint32_t> pass(const std::vector<uint32_t>& pending, BlockFormat f, bool last, MeshResult& r) {
    const uint32_t size = triangle_bytes(f, level(pending[0]));
    pass_buffers_.push_back(std::make_unique<BigArray<uint8_t>>());
    pass_buffers_.back()->allocate(pending.size() * size_t(size), BigArray<uint8_t>::Fill::None);  // every byte encoded
    for (size_t i = 0; i < pending.size(); ++i) slot_[pending[i]] = pass_buffers_.back()->data() + i * size;
    std::vector<uint8_t> ok(pending.size(), 0);
    workers_.parallel_for(uint32_t(pending.size()), [&](uint32_t i) { ok[i] = try_format(pending[i], f); });
    // Which shared edges decode differently, for every same-level neighbour that is or may
    // become coded before t in the sweep below (coded already, or passing this pass): in
    // parallel, as the decoded values do not change during the sweep.
    for (size_t i = 0; i < pending.size(); ++i) passing_[pending[i]] = ok[i];
    workers_.parallel_for(
        uint32_t(pending.size()),
        [&](uint32_t i) {
          if (!ok[i]) return;
          const uint32_t t = pending[i];
          for (uint32_t k = adj_start_[t]; k < adj_start_[t + 1]; ++k) {
            const Neighbour& nb = adj_[k];
            disagree_[k] = (coded_[nb.tri] || passing_[nb.tri]) && level(nb.tri) == level(t) && !edges_agree(t, nb);
          }
        },
        kCheapGrain);
    for (size_t i = 0; i < pending.size(); ++i) passing_[pending[i]] = 0;
    std::vector<uint32_t> passed, repair, rest;
    for (size_t i = 0; i < pending.size(); ++i) {
      const uint32_t t = pending[i];
      if (!ok[i]) {
        rest.push_back(t);
        continue;
      }
      // a same-level neighbour coded earlier in this pass whose shared edge decoded differently
      bool clash = false;
      for (uint32_t k = adj_start_[t]; k < adj_start_[t + 1]; ++k) clash |= coded_[adj_[k].tri] && disagree_[k];
      if (clash) {
        repair.push_back(t);
        continue;
      }
      commit(t, f);
      passed.push_back(t);
    }
    for (const uint32_t t : passed) propagate(t);
    // Repairs, one by one in triangle order: each now carries its coded neighbours' edges.
    for (const uint32_t t : repair) {
      if (try_format(t, f)) {
        commit(t, f);
        propagate(t);
      } else {
        rest.push_back(t);
      }
    }
    std::sort(rest.begin(), rest.end());
    if (last) {
      for (const uint32_t t : rest) {
        if (canceled()) break;
        // The last resort: the first allowed format that reproduces the constrained vertices
        // (lvl3 always does), else the last one; counted as gate failures / mismatches.
        resort_buffers_.emplace_back(new uint8_t[1024]);  // room for any format it may try
        slot_[t] = resort_buffers_.back().get();
        BlockFormat chosen = f;
        for (uint32_t k = 0; k < order_.count; ++k)
          if (try_format_constraints(t, order_.order[k])) {
            chosen = order_.order[k];
            break;
          }
        try_format_constraints(t, chosen);
        const uint16_t* w = work_.data() + start_[t];
        const uint16_t* dec = dec_ + start_[t];
        const uint8_t* con = constrained_.data() + start_[t];
        for (uint32_t i = 0; i < vertex_count(level(t)); ++i) r.edge_mismatches += con[i] && dec[i] != w[i];
        r.gate_failures += !gate(t, chosen, dec);
        commit(t, chosen);
        propagate(t);
      }
      rest.clear();
    }
    return rest;
  }

  MeshResult layout_output(MeshResult& r) {
    uint64_t offset = 0;
    std::vector<uint64_t> offsets(t_);
    for (uint32_t t = 0; t < t_; ++t) {
      const BlockFormat f = BlockFormat(format_[t]);
      if (block_bytes(f) == 128) offset = (offset + 127) / 128 * 128;
      offsets[t] = offset;
      offset += triangle_bytes(f, level(t));
    }
    if (offset > out_.data_capacity || offset > UINT32_MAX) {
      r.status = MeshStatus::BufferTooSmall;
      r.data_size = offset;
      return r;
    }
    for (uint32_t t = 0; t < t_; ++t) ++r.histogram[level(t)][format_[t]];
    workers_.parallel_for(
        t_,
        [&](uint32_t t) {
          const BlockFormat f = BlockFormat(format_[t]);
          const uint32_t lv = level(t), n = vertex_count(lv);
          const uint64_t gap_from = t ? offsets[t - 1] + triangle_bytes(BlockFormat(format_[t - 1]), level(t - 1)) : 0;
          std::memset(out_.data + gap_from, 0, offsets[t] - gap_from);  // alignment padding is zero
          std::memcpy(out_.data + offsets[t], slot_[t], triangle_bytes(f, lv));
          out_.byte_offsets[t] = uint32_t(offsets[t]);
          out_.block_formats[t] = uint16_t(f);
          if (!out_.decoded || direct_) return;
          const uint16_t* dec = dec_ + start_[t];
          uint16_t* dst = out_.decoded + (in_.value_offsets ? in_.value_offsets[t] : start_[t]);
          if (in_.layout == Layout::BirdCurve) {
            std::memcpy(dst, dec, n * sizeof(uint16_t));
          } else {
            const uint16_t* order = detail::kOrders[lv].bird_of_umajor;
            for (uint32_t i = 0; i < n; ++i) dst[i] = dec[order[i]];
          }
        },
        kCheapGrain);
    r.data_size = offset;
    r.status = MeshStatus::Ok;
    return r;
  }

  // ---- the members, all here ----
  // The call: its input, options and caller-owned outputs.
  const MeshInput& in_;
  const CompressOptions& opt_;
  const MeshOutput& out_;
  uint32_t t_;
  // Values and decoding state (the work arrays, per triangle from start_).
  std::vector<uint64_t> start_;    // per triangle: first value in work_ / decoded_
  BigArray<uint16_t> work_;        // what gets encoded: input with neighbours' decoded edges
  BigArray<uint8_t> constrained_;  // per value: must decode exactly to work_
  BigArray<uint16_t> decoded_;
  std::vector<uint8_t> coded_, format_;
  BigArray<uint16_t> edge_dec_;    // per triangle edge: its decoded vertices, first corner first
  std::vector<uint8_t> passing_;   // per triangle: passed the current pass's encode
  std::vector<uint8_t> disagree_;  // per adjacency entry: the shared edge decodes differently
  // Encoded bytes: each pass has a buffer of its pending triangles x the format's size (so
  // memory is touched only for what gets encoded); slot_[t] is t's latest attempt.
  std::vector<std::unique_ptr<BigArray<uint8_t>>> pass_buffers_;
  std::vector<std::unique_ptr<uint8_t[]>> resort_buffers_;
  std::vector<uint8_t*> slot_;
  uint16_t* dec_ = nullptr;  // decoded values: out_.decoded (direct_) or decoded_
  bool direct_ = false;
  Formats order_{};       // of the level being coded
  double mse_limit_ = 0;  // the PSNR gate as a weighted-MSE bound
  // The mesh's topology: dense vertex ids, vertex incidence, neighbours, boundary edges.
  std::vector<Neighbour> adj_;  // neighbours of t at adj_start_[t] .. adj_start_[t + 1]
  std::vector<uint32_t> adj_start_;
  std::vector<uint8_t> boundary_;  // per triangle edge: no other triangle has it
  const uint32_t* ids_ = nullptr;  // per corner: its dense vertex id
  std::vector<uint32_t> ranks_;    // the dense ids, when the input's are not
  uint32_t vertex_ids_ = 0;
  std::vector<uint32_t> inc_start_, inc_;  // per vertex: the triangles using it
  std::vector<uint64_t> corner_source_;    // per vertex: its first corner in work_
  bool manifold_ = true;                   // no edge with more than two triangles
  bool level_jumps_ = false;               // neighbours more than one level apart

  // Declared last, so destroyed first: the helper threads are gone before the buffers above
  // are unmapped (an unmap while a helper spins on another vCPU costs it a TLB shootdown).
  microbake::detail::Workers workers_;
};

}  // namespace

uint64_t compressed_bound(const uint8_t* levels, uint32_t triangle_count, uint32_t formats) {
  const uint32_t allowed = (formats & 0xE) ? (formats & 0xE) : 0xE;
  uint64_t total = 0;
  for (uint32_t t = 0; t < triangle_count; ++t) {
    uint32_t largest = 0;
    for (uint32_t b = 1; b <= 3; ++b)
      if (allowed & (1u << b))
        largest = std::max(largest, triangle_bytes(BlockFormat(b), std::min(levels[t], uint8_t(5))));
    total += largest + 127;
  }
  return total;
}

MeshResult compress_mesh(const MeshInput& input, const CompressOptions& options, const MeshOutput& output,
                         uint32_t* conflicts, uint32_t conflict_capacity) {
  MeshCompressor c(input, options, output);
  return c.run(conflicts, conflict_capacity);
}

void decompress_mesh(uint32_t triangle_count, const uint8_t* levels, const uint8_t* data, const uint32_t* byte_offsets,
                     const uint16_t* block_formats, Layout layout, const uint64_t* value_offsets, uint16_t* values,
                     uint32_t threads) {
  std::vector<uint64_t> starts;
  if (!value_offsets) {
    starts.resize(triangle_count);
    uint64_t s = 0;
    for (uint32_t t = 0; t < triangle_count; ++t) starts[t] = s, s += vertex_count(levels[t]);
    value_offsets = starts.data();
  }
  microbake::detail::Workers workers(threads);
  workers.parallel_for(triangle_count, [&](uint32_t t) {
    decode_triangle(BlockFormat(block_formats[t]), levels[t], data + byte_offsets[t], layout,
                    values + value_offsets[t]);
  });
}

}  // namespace microbake::dispc1
