// What every benchmark measures with: wall and CPU seconds, peak memory, and where the shared
// meshes are. Header-only: each bench/*.cpp is its own executable.
#pragma once

#include <sys/resource.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace pdemesh::bench {

using Clock = std::chrono::steady_clock;

inline double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// CPU time of the process, all threads: the machine is shared, so wall time alone mostly measures
// the load.
inline double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

inline double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // Linux reports KiB
}

// A file under ../shared/data ($PDEMESH_SHARED_DATA overrides), or "" when it is absent.
inline std::string shared(const std::string& rel) {
  const char* env = std::getenv("PDEMESH_SHARED_DATA");
  const std::filesystem::path p =
      std::filesystem::path(env && *env ? env : PDEMESH_SHARED_DATA_DEFAULT) / rel;
  return std::filesystem::exists(p) ? p.string() : std::string();
}

}  // namespace pdemesh::bench
