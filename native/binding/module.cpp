// microbake._native: a thin nanobind layer over the C++ core, one file per area (bindings.h).
// numpy arrays in; numpy arrays, option and result classes with named fields out; argument
// checks at the boundary raise ValueError, native failures microbake.errors exceptions with
// the native reason code; no other logic.
#include <nanobind/nanobind.h>

#include "bindings.h"

NB_MODULE(_native, m) {
  m.doc() = "Microbake's C++ core. Use microbake.grid / bary / dispc1 / omm instead.";
  microbake::binding::bind_grid(m);
  microbake::binding::bind_bary(m);
  microbake::binding::bind_dispc1(m);
  microbake::binding::bind_omm(m);
  microbake::binding::bind_preview(m);
}
