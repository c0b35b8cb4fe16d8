cmake_minimum_required(VERSION 3.25)
project(pdemesh VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

option(PDEMESH_WERROR "Treat warnings as errors (on in CI)" OFF)
option(PDEMESH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(PDEMESH_BUILD_TESTS "Build the GoogleTest suite" ON)
# libFuzzer targets in tests/fuzz (docs/decisions/fuzzing.md): a build folder of its own, configured
# with clang by scripts/fuzz.sh; everything it compiles carries coverage, ASan and UBSan.
option(PDEMESH_FUZZ "Build the libFuzzer targets (clang only; use a separate build folder)" OFF)

add_compile_options(-Wall -Wextra -Wpedantic)
if(PDEMESH_WERROR)
  add_compile_options(-Werror)
endif()
if(PDEMESH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

if(PDEMESH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "PDEMESH_FUZZ=ON needs clang (libFuzzer), not ${CMAKE_CXX_COMPILER_ID}: configure "
                        "a separate build folder with -DCMAKE_CXX_COMPILER=clang++, or run scripts/fuzz.sh")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(draco CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
# PNG and JPEG textures (issue 16): both decode from memory with limits checked before any pixel
# memory is allocated (core/image_io.cpp).
pkg_check_modules(SPNG REQUIRED IMPORTED_TARGET spng)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)

# ---- core: the pipeline library (knows nothing of HTTP) -------------------------------------
file(GLOB PDEMESH_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/core/*.cpp)
add_library(pdemesh_core STATIC ${PDEMESH_CORE_SOURCES})
target_include_directories(pdemesh_core PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pdemesh_core
  PUBLIC Threads::Threads
  PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json draco::draco PkgConfig::SPNG PkgConfig::TURBOJPEG)
# The exact geodesics' front method is 6 % faster at -O3 (bunny_hr, bench_geodesic), with
# bit-identical results (no -ffast-math, no FMA); optimised builds only, so Debug stays -O0. All
# of core/geodesic*.cpp: the solver is split over them, and its hot paths cross files.
file(GLOB PDEMESH_GEODESIC_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/core/geodesic*.cpp)
set_source_files_properties(${PDEMESH_GEODESIC_SOURCES} PROPERTIES
  COMPILE_OPTIONS "$<$<NOT:$<CONFIG:Debug>>:-O3>")

# ---- proto: the API contract (wire conversion); server and client depend on it ---------------
file(GLOB PDEMESH_PROTO_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/proto/*.cpp)
if(PDEMESH_PROTO_SOURCES)
  add_library(pdemesh_proto STATIC ${PDEMESH_PROTO_SOURCES})
  target_link_libraries(pdemesh_proto PUBLIC pdemesh_core nlohmann_json::nlohmann_json)
endif()

# ---- client: the `pdemesh` CLI ---------------------------------------------------------------
pkg_check_modules(HTTPLIB IMPORTED_TARGET cpp-httplib)
file(GLOB PDEMESH_CLIENT_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/client/*.cpp)
if(PDEMESH_CLIENT_SOURCES)
  add_executable(pdemesh ${PDEMESH_CLIENT_SOURCES})
  target_link_libraries(pdemesh PRIVATE pdemesh_core nlohmann_json::nlohmann_json)
  if(TARGET pdemesh_proto)
    target_link_libraries(pdemesh PRIVATE pdemesh_proto)
  endif()
  if(HTTPLIB_FOUND)
    target_link_libraries(pdemesh PRIVATE PkgConfig::HTTPLIB)
  endif()
endif()

# ---- server ---------------------------------------------------------------------------------
file(GLOB PDEMESH_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/server/*.cpp)
if(PDEMESH_SERVER_SOURCES AND HTTPLIB_FOUND)
  # hiredis: the cluster mode's Redis client (server/redis_client.cpp only; never in core/ or
  # proto/). Required rather than optional so that every build has both modes and the cluster
  # tests compile; scripts/setup.sh installs it.
  pkg_check_modules(HIREDIS REQUIRED IMPORTED_TARGET hiredis)
  add_executable(pdemesh-server ${PDEMESH_SERVER_SOURCES})
  target_link_libraries(pdemesh-server PRIVATE pdemesh_proto pdemesh_core PkgConfig::HTTPLIB
                        nlohmann_json::nlohmann_json PkgConfig::HIREDIS)
endif()

# ---- tests: one GoogleTest executable per tests/*_test.cpp ----------------------------------
# Real meshes come from ../shared/data (override with PDEMESH_SHARED_DATA); tests skip when absent.
set(PDEMESH_SHARED_DATA "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Folder of the shared test meshes")
if(PDEMESH_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  file(GLOB PDEMESH_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/*_test.cpp)
  foreach(test_source ${PDEMESH_TEST_SOURCES})
    get_filename_component(test_name ${test_source} NAME_WE)
    add_executable(${test_name} ${test_source} ${CMAKE_SOURCE_DIR}/tests/test_support.cpp)
    target_link_libraries(${test_name} PRIVATE pdemesh_core GTest::gtest_main GTest::gmock
                          Eigen3::Eigen nlohmann_json::nlohmann_json)
    if(TARGET pdemesh_proto)
      target_link_libraries(${test_name} PRIVATE pdemesh_proto)
    endif()
    if(HTTPLIB_FOUND)
      target_link_libraries(${test_name} PRIVATE PkgConfig::HTTPLIB)
    endif()
    target_compile_definitions(${test_name} PRIVATE
      PDEMESH_SHARED_DATA_DEFAULT="${PDEMESH_SHARED_DATA}"
      PDEMESH_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
      PDEMESH_BINARY_DIR="${CMAKE_BINARY_DIR}")
    gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endforeach()
endif()

# ---- benchmarks: built only on request (`cmake --build build --target bench`) ---------------
file(GLOB PDEMESH_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/*.cpp)
set(PDEMESH_BENCH_TARGETS)
foreach(bench_source ${PDEMESH_BENCH_SOURCES})
  get_filename_component(bench_name ${bench_source} NAME_WE)
  add_executable(${bench_name} EXCLUDE_FROM_ALL ${bench_source})
  target_link_libraries(${bench_name} PRIVATE pdemesh_core Eigen3::Eigen nlohmann_json::nlohmann_json)
  target_compile_definitions(${bench_name} PRIVATE PDEMESH_SHARED_DATA_DEFAULT="${PDEMESH_SHARED_DATA}")
  list(APPEND PDEMESH_BENCH_TARGETS ${bench_name})
endforeach()
# Peers for the benchmarks (OpenMesh's decimater, CGAL's exact geodesics) are optional.
find_package(OpenMesh CONFIG QUIET)
if(OpenMesh_FOUND)
  foreach(b ${PDEMESH_BENCH_TARGETS})
    target_link_libraries(${b} PRIVATE OpenMeshCore OpenMeshTools)
    target_compile_definitions(${b} PRIVATE PDEMESH_HAVE_OPENMESH=1)
  endforeach()
endif()
if(PDEMESH_BENCH_TARGETS)
  add_custom_target(bench DEPENDS ${PDEMESH_BENCH_TARGETS})
  foreach(b ${PDEMESH_BENCH_TARGETS})
    add_custom_command(TARGET bench POST_BUILD COMMAND $<TARGET_FILE:${b}> VERBATIM)
  endforeach()
endif()

# CGAL (header-only, the exact-geodesics reference) needs GMP and MPFR at link time.
foreach(t geodesic_cgal_test bench_geodesic)
  if(TARGET ${t})
    target_link_libraries(${t} PRIVATE gmp mpfr)
  endif()
endforeach()

# The glTF cross-check compiles tinygltf itself (never Debian's libtinygltf.so) and asks the dynamic
# linker (dladdr) whether its copy or libdraco's runs.
if(TARGET gltf_crosscheck_test)
  target_link_libraries(gltf_crosscheck_test PRIVATE ${CMAKE_DL_LIBS})
endif()

# ---- JavaScript checks (independent glTF validator, Draco decoder, browser): tests/js/*.test.mjs
# Each runs with node from web/node_modules; they get the build folder and the source folder.
if(PDEMESH_BUILD_TESTS)
  find_program(NODE_EXECUTABLE node)
  file(GLOB PDEMESH_JS_TESTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/js/*.test.mjs)
  foreach(js_test ${PDEMESH_JS_TESTS})
    get_filename_component(js_name ${js_test} NAME_WE)
    if(NODE_EXECUTABLE)
      add_test(NAME js_${js_name} COMMAND ${NODE_EXECUTABLE} ${js_test})
      set_tests_properties(js_${js_name} PROPERTIES TIMEOUT 600 ENVIRONMENT
        "PDEMESH_BINARY_DIR=${CMAKE_BINARY_DIR};PDEMESH_SOURCE_DIR=${CMAKE_SOURCE_DIR};PDEMESH_SHARED_DATA=${PDEMESH_SHARED_DATA};NODE_PATH=${CMAKE_SOURCE_DIR}/web/node_modules"
        SKIP_RETURN_CODE 77)
    endif()
  endforeach()
endif()

# The code format (.clang-format): the sources as committed must be formatted (scripts/format.sh).
if(PDEMESH_BUILD_TESTS)
  add_test(NAME format_check COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/format.sh --check)
  set_tests_properties(format_check PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()

# The appearance test encodes Draco meshes with attributes to read them back.
if(TARGET appearance_io_test)
  target_link_libraries(appearance_io_test PRIVATE draco::draco)
endif()

# The CLI test runs the `pdemesh` binary.
if(TARGET cli_test AND TARGET pdemesh)
  add_dependencies(cli_test pdemesh)
endif()

# ---- service extras: SHA-256 and random ids from OpenSSL's libcrypto (already a dependency of
# cpp-httplib); the server benchmark and test talk HTTP -------------------------------------------
if(TARGET pdemesh-server)
  find_package(OpenSSL REQUIRED COMPONENTS Crypto)
  target_link_libraries(pdemesh-server PRIVATE OpenSSL::Crypto)
  if(TARGET server_test)
    target_link_libraries(server_test PRIVATE OpenSSL::Crypto)
    add_dependencies(server_test pdemesh-server)
    foreach(t server_test server_abuse_test server_fault_test server_redis_test)
      if(TARGET ${t})
        add_dependencies(${t} pdemesh-server)
        target_sources(${t} PRIVATE ${CMAKE_SOURCE_DIR}/tests/server_support.cpp)
      endif()
    endforeach()
    if(TARGET server_redis_test)
      target_link_libraries(server_redis_test PRIVATE OpenSSL::Crypto)
    endif()
    if(TARGET pdemesh)
      add_dependencies(server_test pdemesh)
    endif()
  endif()
  foreach(b bench_server bench_redis bench_slow_clients bench_load)
    if(TARGET ${b})
      target_link_libraries(${b} PRIVATE PkgConfig::HTTPLIB)
      add_dependencies(${b} pdemesh-server)
      target_compile_definitions(${b} PRIVATE PDEMESH_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
    endif()
  endforeach()
endif()

if(PDEMESH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
