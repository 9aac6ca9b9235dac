# Build of the generated LMPC solver (written by `stepmpc codegen`; no Python needed).
#   cmake -S generated -B build/lmpc-native -DCMAKE_BUILD_TYPE=Release && cmake --build build/lmpc-native
# aarch64:  add -DCMAKE_TOOLCHAIN_FILE=generated/toolchain-aarch64.cmake
# Targets: stepmpc_lmpc_static (libstepmpc_lmpc.a), stepmpc_lmpc (libstepmpc_lmpc.so), lmpc_test.
cmake_minimum_required(VERSION 3.13)
project(stepmpc_lmpc C)

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# -O3 (OSQP's own Makefile has no -O flag: 4x slower); -ffp-contract=off keeps results bitwise
# equal across x86-64 and aarch64 (no fused multiply-add contraction).
set(CMAKE_C_FLAGS_RELEASE "-O3 -DNDEBUG")
set(STEPMPC_LMPC_FLAGS -ffp-contract=off -fno-math-errno)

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
target_compile_options(stepmpc_lmpc_objects PRIVATE ${STEPMPC_LMPC_FLAGS})
set_target_properties(stepmpc_lmpc_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(stepmpc_lmpc_static STATIC $<TARGET_OBJECTS:stepmpc_lmpc_objects>)
set_target_properties(stepmpc_lmpc_static PROPERTIES OUTPUT_NAME stepmpc_lmpc)
target_include_directories(stepmpc_lmpc_static PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stepmpc_lmpc_static PUBLIC m)

add_library(stepmpc_lmpc SHARED $<TARGET_OBJECTS:stepmpc_lmpc_objects>)
target_include_directories(stepmpc_lmpc PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stepmpc_lmpc PUBLIC m)

add_executable(lmpc_test ${CMAKE_CURRENT_SOURCE_DIR}/src/lmpc_test.c)
target_compile_options(lmpc_test PRIVATE ${STEPMPC_LMPC_FLAGS})
target_link_libraries(lmpc_test PRIVATE stepmpc_lmpc_static)

install(TARGETS stepmpc_lmpc stepmpc_lmpc_static lmpc_test)
install(FILES include/stepmpc_lmpc.h include/stepmpc_lmpc_dims.h DESTINATION include)
