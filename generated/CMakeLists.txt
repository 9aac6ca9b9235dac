# Build of the generated LMPC and TSC (written by `stepmpc codegen`; no Python needed).
#   cmake -S generated -B build/lmpc-native -DCMAKE_BUILD_TYPE=Release && cmake --build build/lmpc-native
# aarch64:  add -DCMAKE_TOOLCHAIN_FILE=generated/toolchain-aarch64.cmake
# Targets: stepmpc_lmpc_static (libstepmpc_lmpc.a), stepmpc_lmpc (libstepmpc_lmpc.so), lmpc_test;
# stepmpc_tsc_static (libstepmpc_tsc.a), stepmpc_tsc (libstepmpc_tsc.so), tsc_test; solvers_test
# (both libraries in one program); DAQP, which both solvers use (the TSC's QP, the LMPC's condensed
# one), is a library of its own, stepmpc_daqp (.so) and stepmpc_daqp_static (.a), so that a process
# or program that links both has one copy of it (the shared libraries find it beside them, $ORIGIN).
cmake_minimum_required(VERSION 3.13)
project(stepmpc C)

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# -O3 (OSQP's own Makefile has no -O flag: 4x slower); -ffp-contract=off keeps results bitwise
# equal across x86-64 and aarch64 (no fused multiply-add contraction).
set(CMAKE_C_FLAGS_RELEASE "-O3 -DNDEBUG")
set(STEPMPC_FLAGS -ffp-contract=off -fno-math-errno)

# --- DAQP (vendored, daqp/README.md): the TSC's solver and the LMPC's condensed one ---
# DAQP's sources build warning-free as they are: no exemption.
file(GLOB DAQP_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/daqp/src/*.c)
add_library(stepmpc_daqp_objects OBJECT ${DAQP_SOURCES})
target_include_directories(stepmpc_daqp_objects PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/daqp/include)
target_compile_options(stepmpc_daqp_objects PRIVATE ${STEPMPC_FLAGS})
set_target_properties(stepmpc_daqp_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)
add_library(stepmpc_daqp_static STATIC $<TARGET_OBJECTS:stepmpc_daqp_objects>)
set_target_properties(stepmpc_daqp_static PROPERTIES OUTPUT_NAME stepmpc_daqp)
target_link_libraries(stepmpc_daqp_static PUBLIC m)
add_library(stepmpc_daqp SHARED $<TARGET_OBJECTS:stepmpc_daqp_objects>)
target_link_libraries(stepmpc_daqp PUBLIC m)
# The solvers' shared libraries load libstepmpc_daqp.so from their own directory (the build dir,
# or the install's lib/), wherever that is.
set(STEPMPC_RPATH BUILD_WITH_INSTALL_RPATH ON INSTALL_RPATH "\$ORIGIN")

# --- the LMPC: CasADi QP data and SRB model, OSQP's embedded solver, the condensed DAQP solver ---
file(GLOB OSQP_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/osqp/src/*.c)
set(CASADI_SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/src/stepmpc_lmpc_casadi.c)
set(OSQP_WORKSPACE_SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/osqp/stepmpc_lmpc_osqp_workspace.c)
set(SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/stepmpc_lmpc.c ${CASADI_SOURCE} ${OSQP_WORKSPACE_SOURCE} ${OSQP_SOURCES})

# The project builds warning-free with -Wall -Wextra -Werror in CMAKE_C_FLAGS (gcc and clang; CI
# checks both). Our own files need no exemption; the emitted code of others gets exactly the
# exemptions it needs, per file group, since we do not edit what codegen emits:
# - CasADi gives every function the uniform signature (arg, res, iw, w, mem), used or not.
set_source_files_properties(${CASADI_SOURCE} PROPERTIES COMPILE_OPTIONS "-Wno-unused-parameter")
# - OSQP's workspace initialises its structs positionally and leaves the trailing fields
#   (OSQPCscMatrix.owned, qdldl_solver.adj) to the implicit zero, which is what they must be.
set_source_files_properties(${OSQP_WORKSPACE_SOURCE} PROPERTIES COMPILE_OPTIONS "-Wno-missing-field-initializers")
# - OSQP's library sources in embedded mode: error.c's printing stubs ignore their arguments
#   and have empty if bodies, kkt.c and csc_utils.c keep static helpers only the non-embedded
#   build calls, auxil.c mixes && and || without parentheses.
set_source_files_properties(${OSQP_SOURCES} PROPERTIES COMPILE_OPTIONS
  "-Wno-unused-parameter;-Wno-empty-body;-Wno-unused-function;-Wno-parentheses")
set(INCLUDES
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${CMAKE_CURRENT_SOURCE_DIR}/src
  ${CMAKE_CURRENT_SOURCE_DIR}/osqp
  ${CMAKE_CURRENT_SOURCE_DIR}/osqp/inc/public
  ${CMAKE_CURRENT_SOURCE_DIR}/osqp/inc/private)

add_library(stepmpc_lmpc_objects OBJECT ${SOURCES})
target_include_directories(stepmpc_lmpc_objects PRIVATE ${INCLUDES})
# -funroll-loops: OSQP's ADMM iteration is short sparse loops (triangular solves with the KKT
# factor, 7.5 entries a column; CSC products; vector updates). Unrolled, a solve takes 11 % fewer
# instructions (callgrind, `stepmpc bench lmpc`'s problems) and about 9 % less time, bitwise the
# same results (no reassociation without -ffast-math).
target_compile_options(stepmpc_lmpc_objects PRIVATE ${STEPMPC_FLAGS} -funroll-loops)
set_target_properties(stepmpc_lmpc_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The condensed solver and its condensing: DAQP's headers, not OSQP's (both have a types.h).
add_library(stepmpc_lmpc_condensed_objects OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/stepmpc_lmpc_condensed.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/lmpc_condense.c)
target_include_directories(stepmpc_lmpc_condensed_objects PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR}/daqp/include)
# -funroll-loops: the condensing and the LDP are short row-contiguous multiply-adds (vectorised),
# whose loop overhead unrolling halves.
target_compile_options(stepmpc_lmpc_condensed_objects PRIVATE ${STEPMPC_FLAGS} -funroll-loops)
set_target_properties(stepmpc_lmpc_condensed_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(stepmpc_lmpc_static STATIC $<TARGET_OBJECTS:stepmpc_lmpc_objects>
  $<TARGET_OBJECTS:stepmpc_lmpc_condensed_objects>)
set_target_properties(stepmpc_lmpc_static PROPERTIES OUTPUT_NAME stepmpc_lmpc)
target_include_directories(stepmpc_lmpc_static PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stepmpc_lmpc_static PUBLIC stepmpc_daqp_static m)

add_library(stepmpc_lmpc SHARED $<TARGET_OBJECTS:stepmpc_lmpc_objects> $<TARGET_OBJECTS:stepmpc_lmpc_condensed_objects>)
target_include_directories(stepmpc_lmpc PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stepmpc_lmpc PUBLIC stepmpc_daqp m)
set_target_properties(stepmpc_lmpc PROPERTIES ${STEPMPC_RPATH})

add_executable(lmpc_test ${CMAKE_CURRENT_SOURCE_DIR}/src/lmpc_test.c)
target_compile_options(lmpc_test PRIVATE ${STEPMPC_FLAGS})
target_link_libraries(lmpc_test PRIVATE stepmpc_lmpc_static)

# --- the TSC: CasADi QP data (full-body terms and tasks), DAQP ---
# The TSC's CasADi code gets the LMPC's exemption (the uniform signature).
set(TSC_CASADI_SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/src/stepmpc_tsc_casadi.c)
set_source_files_properties(${TSC_CASADI_SOURCE} PROPERTIES COMPILE_OPTIONS "-Wno-unused-parameter")

# Its own include directories: DAQP's headers have generic names (types.h, utils.h, ...).
add_library(stepmpc_tsc_objects OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/stepmpc_tsc.c ${TSC_CASADI_SOURCE})
target_include_directories(stepmpc_tsc_objects PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR}/daqp/include)
# The TSC's DAQP sets its dense QP up afresh every tick (H changes with q): the Cholesky factor of
# H, its inverse and M = A R^-1 are most of the TSC's instructions. -funroll-loops, and AVX2
# (-march=x86-64-v3, Haswell and later) where the x86-64 build machine has it: 20 % fewer
# instructions in the TSC a tick (callgrind, a replayed lockstep walk: 0.43 M -> 0.34 M), bitwise
# the same results (no fused multiply-add with -ffp-contract=off, no reassociation).
set(STEPMPC_TSC_FLAGS -funroll-loops)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND NOT CMAKE_CROSSCOMPILING)
  include(CheckCSourceRuns)
  check_c_source_runs("int main(void) { return !__builtin_cpu_supports(\"avx2\"); }" STEPMPC_BUILD_HAS_AVX2)
  if(STEPMPC_BUILD_HAS_AVX2)
    list(APPEND STEPMPC_TSC_FLAGS -march=x86-64-v3)
  endif()
endif()
target_compile_options(stepmpc_tsc_objects PRIVATE ${STEPMPC_FLAGS} ${STEPMPC_TSC_FLAGS})
set_target_properties(stepmpc_tsc_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(stepmpc_tsc_static STATIC $<TARGET_OBJECTS:stepmpc_tsc_objects>)
set_target_properties(stepmpc_tsc_static PROPERTIES OUTPUT_NAME stepmpc_tsc)
target_include_directories(stepmpc_tsc_static PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stepmpc_tsc_static PUBLIC stepmpc_daqp_static m)

add_library(stepmpc_tsc SHARED $<TARGET_OBJECTS:stepmpc_tsc_objects>)
target_include_directories(stepmpc_tsc PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stepmpc_tsc PUBLIC stepmpc_daqp m)
set_target_properties(stepmpc_tsc PROPERTIES ${STEPMPC_RPATH})

add_executable(tsc_test ${CMAKE_CURRENT_SOURCE_DIR}/src/tsc_test.c)
target_compile_options(tsc_test PRIVATE ${STEPMPC_FLAGS})
target_link_libraries(tsc_test PRIVATE stepmpc_tsc_static)

add_executable(solvers_test ${CMAKE_CURRENT_SOURCE_DIR}/src/solvers_test.c)
target_compile_options(solvers_test PRIVATE ${STEPMPC_FLAGS})
target_link_libraries(solvers_test PRIVATE stepmpc_lmpc_static stepmpc_tsc_static)

install(TARGETS stepmpc_lmpc stepmpc_lmpc_static lmpc_test stepmpc_tsc stepmpc_tsc_static tsc_test solvers_test
  stepmpc_daqp stepmpc_daqp_static)
install(FILES include/stepmpc_lmpc.h include/stepmpc_lmpc_dims.h include/stepmpc_tsc.h include/stepmpc_tsc_dims.h
  DESTINATION include)
