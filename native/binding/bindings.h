// The parts of microbake._native, one per area of the core; module.cpp calls each once.
#pragma once

#include <nanobind/nanobind.h>

namespace microbake::binding {

void bind_grid(nanobind::module_& m);     // grid.cpp: bird curve, u-major, block splits
void bind_bary(nanobind::module_& m);     // bary.cpp: validate, property table, serialize
void bind_dispc1(nanobind::module_& m);   // dispc1.cpp: block / triangle / mesh codec
void bind_omm(nanobind::module_& m);      // omm.cpp: the opacity micromap baker
void bind_preview(nanobind::module_& m);  // preview.cpp: the OMM preview rasteriser

}  // namespace microbake::binding
