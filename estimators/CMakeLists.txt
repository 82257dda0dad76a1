# SPDX-License-Identifier: MIT
# Pure estimation math on Eigen: no I/O, no system calls, no heap allocation in any per-sample call.
# gripforce_estimators is what runs: the estimators, the GP kernel, predictor and model codec. gripforced links it.
add_library(gripforce_estimators STATIC
  estimator.cpp
  velocity_filter.cpp
  dynamic_model.cpp
  dynamic_ukf.cpp
  gp_kernel.cpp
  gp_ukf.cpp
  gp_features.cpp
  gp_predictor.cpp
  gp_estimator.cpp
  gp_model_format.cpp
  session_offset.cpp
)
target_include_directories(gripforce_estimators PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gripforce_estimators PUBLIC Eigen3::Eigen gripforce_options)

# gripforce_training is the offline GP training (NLopt, dynamic-size Eigen, subset selection, coupling fit),
# for the CLI and the tests only: gripforced must never link it (test gripforced_links_no_training). Its
# source stays beside the run-time GP files it builds on (gp_train.hpp includes gp_kernel.hpp and
# gp_model.hpp), so includes read "estimators/gp_train.hpp" as before; the boundary is this target.
#
# GRIPFORCE_TRAINING_MARCH: -march= for the training code alone (docs/performance.md, "Training"). Eigen's
# blocked Cholesky, triangular solves and GEMM then use the host's vector units (AVX2/AVX-512) instead of
# baseline x86-64's SSE2. Empty (the CMake default, and the release preset that packages build from) keeps
# baseline x86-64; the default preset, which CI and developers build and run on one machine, sets `native`.
# Never applied to gripforce_estimators (gripforced's run-time code picks its AVX2 kernels at run time), and
# gripforced does not link this library; with it set, `gripforce` and the tests need a CPU with that ISA.
#
# Only gp_train_lml.cpp (the O(N³) LML and gradient) gets the flag. Isolation: Eigen is header-only, so its
# templates (GEMM, LLT, ...) are instantiated there and in the run-time sources alike, under the same names, and the linker keeps one copy of each: a baseline caller picked
# from gp_model_format.o would run the whole training on SSE2, or an AVX-512 one the run-time code. So the
# -march object is relinked (ld -r --force-group-allocation: no COMDAT groups left) and every weak symbol it
# defines (inline functions, template instances) made local (objcopy; the unique-global statics of inline
# functions, which objcopy cannot make local, renamed): it keeps its own copies, and nobody else gets them. Eigen aligns its heap blocks to the widest vector (64 bytes with AVX-512, 16 in baseline code), so
# no Eigen object crosses that file's interface (gp_train_lml.hpp: arrays and an opaque workspace). GCC 12 warns falsely
# (-W[maybe-]uninitialized, the `__Y` of its own avx512fintrin.h as Eigen uses it): those are off for this object.
set(GRIPFORCE_TRAINING_MARCH "" CACHE STRING
    "-march= for the offline training library only (e.g. native, x86-64-v3); empty: baseline x86-64")
if(GRIPFORCE_TRAINING_MARCH)
  add_library(gripforce_training_march OBJECT gp_train_lml.cpp)
  target_link_libraries(gripforce_training_march PRIVATE gripforce_estimators NLopt::nlopt)
  target_compile_options(gripforce_training_march PRIVATE -march=${GRIPFORCE_TRAINING_MARCH}
                                                          -Wno-uninitialized -Wno-maybe-uninitialized)
  set(isolated ${CMAKE_CURRENT_BINARY_DIR}/gp_train_lml_isolated.o)
  add_custom_command(
    OUTPUT ${isolated}
    COMMAND ${CMAKE_LINKER} -r --force-group-allocation -o ${isolated} $<TARGET_OBJECTS:gripforce_training_march>
    COMMAND sh -c "${CMAKE_NM} --defined-only -P \"$1\" | awk '$2 == \"W\" || $2 == \"V\" {print $1}' > \"$1.local\" && ${CMAKE_NM} --defined-only -P \"$1\" | awk '$2 == \"u\" {print $1, $1 \"_gripforce_march\"}' > \"$1.renamed\" && ${CMAKE_OBJCOPY} --localize-symbols=\"$1.local\" --redefine-syms=\"$1.renamed\" \"$1\"" sh ${isolated}
    DEPENDS $<TARGET_OBJECTS:gripforce_training_march>
    COMMAND_EXPAND_LISTS VERBATIM
    COMMENT "gp_train_lml.cpp (-march=${GRIPFORCE_TRAINING_MARCH}): its inline and template code made local")
  add_library(gripforce_training STATIC gp_train.cpp ${isolated})
else()
  add_library(gripforce_training STATIC gp_train.cpp gp_train_lml.cpp)
endif()
target_link_libraries(gripforce_training PUBLIC gripforce_estimators PRIVATE NLopt::nlopt)
