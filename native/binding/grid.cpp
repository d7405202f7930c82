// microbake._native, grid part: micro-vertex / micro-triangle indices (u-major, bird curve),
// point -> micro-triangle, vertex level and type, DispC1 block splits.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include <tuple>
#include <vector>

#include "bindings.h"
#include "common.h"
#include "microbake/bird_curve.h"

namespace microbake::binding {
namespace {

using namespace nb::literals;
namespace mb = microbake;

void check_vertex(uint32_t u, uint32_t v, uint32_t level) {
  check_level(level);
  if (uint64_t(u) + v > (uint64_t(1) << level))
    throw nb::value_error("micro-vertex (u, v) is outside the triangle: u + v > 2^level");
}

void check_cell(uint32_t u, uint32_t v, uint32_t upper, uint32_t level) {
  check_level(level);
  const uint64_t n = uint64_t(1) << level;
  if (upper > 1 || uint64_t(u) + v + 1 + upper > n)
    throw nb::value_error("grid cell is outside the triangle: u + v must be <= 2^level - 1 (lower) or - 2 (upper)");
}

nb::tuple triangle_tuple(const mb::MicroTriangle& t) {
  return nb::make_tuple(t.w.u, t.w.v, t.u.u, t.u.v, t.v.u, t.v.v, t.flipped);
}

// Index <-> coordinates of one vertex, cell or micro-triangle.
void bind_indices(nb::module_& m) {
  m.def(
      "vertex_count",
      [](uint32_t level) {
        check_level(level);
        return mb::vertex_count(level);
      },
      "level"_a);
  m.def(
      "triangle_count",
      [](uint32_t level) {
        check_level(level);
        return mb::triangle_count(level);
      },
      "level"_a);
  m.def(
      "umajor_vertex_index",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return mb::umajor_vertex_index(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "umajor_vertex",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::vertex_count(level), "vertex");
        const auto p = mb::umajor_vertex(index, level);
        return std::make_tuple(p.u, p.v);
      },
      "index"_a, "level"_a);
  m.def(
      "bird_vertex_index",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return mb::bird_vertex_index(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "bird_vertex",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::vertex_count(level), "vertex");
        const auto p = mb::bird_vertex(index, level);
        return std::make_tuple(p.u, p.v);
      },
      "index"_a, "level"_a);
  m.def(
      "umajor_triangle_index",
      [](uint32_t u, uint32_t v, uint32_t upper, uint32_t level) {
        check_cell(u, v, upper, level);
        return mb::umajor_triangle_index({u, v, upper}, level);
      },
      "u"_a, "v"_a, "upper"_a, "level"_a);
  m.def(
      "umajor_triangle_cell",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        const auto c = mb::umajor_triangle_cell(index, level);
        return std::make_tuple(c.u, c.v, c.upper);
      },
      "index"_a, "level"_a);
  m.def(
      "umajor_triangle",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        return triangle_tuple(mb::umajor_triangle(index, level));
      },
      "index"_a, "level"_a);
  m.def(
      "bird_triangle_index",
      [](uint32_t u, uint32_t v, uint32_t upper, uint32_t level) {
        check_cell(u, v, upper, level);
        return mb::bird_triangle_index({u, v, upper}, level);
      },
      "u"_a, "v"_a, "upper"_a, "level"_a);
  m.def(
      "bird_triangle_cell",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        const auto c = mb::bird_triangle_cell(index, level);
        return std::make_tuple(c.u, c.v, c.upper);
      },
      "index"_a, "level"_a);
  m.def(
      "bird_triangle",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        return triangle_tuple(mb::bird_triangle(index, level));
      },
      "index"_a, "level"_a);
  m.def(
      "bird_triangle_at",
      [](float u, float v, uint32_t level) {
        check_level(level);
        return mb::bird_triangle_at(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "vertex_level",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return mb::vertex_level(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "vertex_type",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return uint32_t(mb::vertex_type(u, v, level));
      },
      "u"_a, "v"_a, "level"_a);
}

// Whole tables of one level, and the point lookup over arrays.
void bind_tables(nb::module_& m) {
  m.def(
      "umajor_to_bird_vertices",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(mb::vertex_count(level));
        mb::fill_umajor_to_bird_vertices(level, out.data());
        const size_t n = out.size();
        return owned_array(std::move(out), {n});
      },
      "level"_a);
  m.def(
      "bird_vertices",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(2 * size_t(mb::vertex_count(level)));
        mb::fill_bird_vertices(level, out.data());
        const size_t n = out.size() / 2;
        return owned_array(std::move(out), {n, 2});
      },
      "level"_a);
  m.def(
      "bird_triangles",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(7 * size_t(mb::triangle_count(level)));
        mb::fill_bird_triangles(level, out.data());
        const size_t n = out.size() / 7;
        return owned_array(std::move(out), {n, 7});
      },
      "level"_a);
  m.def(
      "umajor_triangles",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(7 * size_t(mb::triangle_count(level)));
        mb::fill_umajor_triangles(level, out.data());
        const size_t n = out.size() / 7;
        return owned_array(std::move(out), {n, 7});
      },
      "level"_a);

  m.def(
      "block_splits",
      [](uint32_t base_level, uint32_t block_level) {
        check_level(base_level, 12);
        check_level(block_level);
        const uint32_t depth = base_level > block_level ? base_level - block_level : 0;
        const size_t count = mb::triangle_count(depth);
        std::vector<uint32_t> out(9 * count);
        for (uint32_t k = 0; k < count; ++k) {
          const auto b = mb::block_split(k, base_level, block_level);
          uint32_t* o = out.data() + 9 * size_t(k);
          o[0] = b.corners.w.u, o[1] = b.corners.w.v, o[2] = b.corners.u.u, o[3] = b.corners.u.v;
          o[4] = b.corners.v.u, o[5] = b.corners.v.v, o[6] = b.corners.flipped, o[7] = b.sign_bits;
          o[8] = b.base_edge_indices;
        }
        return owned_array(std::move(out), {count, 9});
      },
      "base_level"_a, "block_level"_a);

  m.def(
      "grid_bird_triangles_at",
      [](F32 u, F32 v, uint32_t level) {
        check_level(level);
        if (u.shape(0) != v.shape(0)) throw nb::value_error("u and v need the same length");
        const size_t n = u.shape(0);
        RawArray<uint32_t> out(n);
        for (size_t i = 0; i < n; ++i) out.data[i] = mb::bird_triangle_at(u.data()[i], v.data()[i], level);
        return out.release({n});
      },
      "u"_a, "v"_a, "level"_a);
}

}  // namespace

void bind_grid(nb::module_& m) {
  m.attr("MAX_BARY_LEVEL") = mb::kMaxBaryLevel;
  bind_indices(m);
  bind_tables(m);
}

}  // namespace microbake::binding
