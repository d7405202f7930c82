cmake_minimum_required(VERSION 3.18)
project(microbake_native LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MICROBAKE_PYTHON "Build the nanobind module microbake._native" ON)
option(MICROBAKE_WERROR "Treat warnings as errors" OFF)
option(MICROBAKE_SANITIZE "Build the native tools with ASan + UBSan" OFF)
option(MICROBAKE_TSAN "Build the native tools with ThreadSanitizer" OFF)
option(MICROBAKE_TOOLS "Build the native tools (bary_check, bary_mutate)" OFF)
option(MICROBAKE_FUZZ "Build the libFuzzer target (needs clang)" OFF)
option(MICROBAKE_BENCH "Build the native benchmarks in ../bench/native" OFF)

set(MICROBAKE_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align)
if(MICROBAKE_WERROR)
  list(APPEND MICROBAKE_WARNINGS -Werror)
endif()
set(MICROBAKE_SANITIZER_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)

add_library(microbake_core STATIC
  src/bird_curve.cpp
  src/bary_properties.cpp
  src/bary_validate.cpp
  src/bary_problems.cpp
  src/bary_write.cpp
  src/dispc1_decode.cpp
  src/dispc1_encode.cpp
  src/dispc1_mesh.cpp
  src/pages.cpp
  src/omm_bake.cpp
  src/omm_preview.cpp
)
# The preview's pixels are defined by double operations in a fixed order (omm_preview.h):
# no fused multiply-add, whatever the target.
set_source_files_properties(src/omm_preview.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_include_directories(microbake_core PUBLIC include)
target_compile_options(microbake_core PRIVATE ${MICROBAKE_WARNINGS})
set_target_properties(microbake_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(MICROBAKE_SANITIZE OR MICROBAKE_FUZZ)
  target_compile_options(microbake_core PUBLIC ${MICROBAKE_SANITIZER_FLAGS} -g)
  target_link_options(microbake_core PUBLIC ${MICROBAKE_SANITIZER_FLAGS})
endif()
if(MICROBAKE_TSAN)
  target_compile_options(microbake_core PUBLIC -fsanitize=thread -fno-omit-frame-pointer -g)
  target_link_options(microbake_core PUBLIC -fsanitize=thread)
endif()
if(MICROBAKE_FUZZ)
  # coverage instrumentation of the code under test, not only of the fuzz entry point
  target_compile_options(microbake_core PRIVATE -fsanitize=fuzzer-no-link)
endif()

if(MICROBAKE_TOOLS)
  # bary_check: validates files and prints the problems (the vector tests run it under the
  # sanitizers); bary_mutate: feeds random byte mutations of seed files to the parser.
  add_executable(bary_check tools/bary_check.cpp)
  target_link_libraries(bary_check PRIVATE microbake_core)
  target_compile_options(bary_check PRIVATE ${MICROBAKE_WARNINGS})
  add_executable(bary_mutate fuzz/bary_mutate.cpp fuzz/bary_fuzz_target.cpp)
  target_link_libraries(bary_mutate PRIVATE microbake_core)
  target_compile_options(bary_mutate PRIVATE ${MICROBAKE_WARNINGS})
  # threads_check: the threaded entry points, outputs compared across thread counts (run
  # under ThreadSanitizer with MICROBAKE_TSAN)
  add_executable(threads_check tools/threads_check.cpp)
  target_link_libraries(threads_check PRIVATE microbake_core)
  target_compile_options(threads_check PRIVATE ${MICROBAKE_WARNINGS})
endif()

if(MICROBAKE_FUZZ)
  add_executable(bary_fuzz fuzz/bary_fuzz_target.cpp)
  target_compile_options(bary_fuzz PRIVATE -fsanitize=fuzzer ${MICROBAKE_WARNINGS})
  target_link_options(bary_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_libraries(bary_fuzz PRIVATE microbake_core)
endif()

if(MICROBAKE_BENCH)
  add_executable(bench_grid ${CMAKE_CURRENT_SOURCE_DIR}/../bench/native/bench_grid.cpp)
  target_link_libraries(bench_grid PRIVATE microbake_core)
  target_compile_options(bench_grid PRIVATE ${MICROBAKE_WARNINGS})
  add_executable(bench_dispc1 ${CMAKE_CURRENT_SOURCE_DIR}/../bench/native/bench_dispc1.cpp)
  target_link_libraries(bench_dispc1 PRIVATE microbake_core)
  target_compile_options(bench_dispc1 PRIVATE ${MICROBAKE_WARNINGS})
endif()

if(MICROBAKE_PYTHON)
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  if(NOT nanobind_ROOT)
    execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
      OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
  endif()
  find_package(nanobind CONFIG REQUIRED)
  # One binding file per area of the core (binding/bindings.h); module.cpp calls them.
  nanobind_add_module(_native NB_STATIC
    binding/module.cpp
    binding/grid.cpp
    binding/bary.cpp
    binding/dispc1.cpp
    binding/omm.cpp
    binding/preview.cpp
  )
  target_link_libraries(_native PRIVATE microbake_core)
  # nanobind's headers are not -Wshadow / -Wpedantic clean: the binding gets the basic set.
  target_compile_options(_native PRIVATE -Wall -Wextra $<$<BOOL:${MICROBAKE_WERROR}>:-Werror>)
  install(TARGETS _native LIBRARY DESTINATION microbake)
endif()
