# libFuzzer targets (PDEMESH_FUZZ=ON, clang only; scripts/fuzz.sh configures build-fuzz/ and runs
# them). The top-level CMakeLists.txt compiles core and proto with -fsanitize=fuzzer-no-link and
# ASan+UBSan when this option is on; each target links libFuzzer's main.
file(GLOB PDEMESH_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
set(PDEMESH_FUZZ_TARGETS)
foreach(fuzz_source ${PDEMESH_FUZZ_SOURCES})
  get_filename_component(fuzz_name ${fuzz_source} NAME_WE)
  add_executable(${fuzz_name} ${fuzz_source})
  target_link_libraries(${fuzz_name} PRIVATE pdemesh_core)
  target_link_options(${fuzz_name} PRIVATE -fsanitize=fuzzer)
  list(APPEND PDEMESH_FUZZ_TARGETS ${fuzz_name})
endforeach()
target_link_libraries(fuzz_job_options PRIVATE pdemesh_proto)
add_custom_target(fuzz DEPENDS ${PDEMESH_FUZZ_TARGETS})
