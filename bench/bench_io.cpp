// Reading + cleaning the 871k-face Stanford dragon GLB (issue 2 target: < 1 s, < 500 MB peak).
// Prints figures; asserts nothing (tests never time). Usage: bench_io [MESH ...]
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "core/clean.h"
#include "core/mesh_io.h"

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double cpu_seconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

long peak_rss_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024;  // Linux reports kilobytes
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) files.push_back(argv[i]);
  if (files.empty()) {
    const std::string data = PDEMESH_SHARED_DATA_DEFAULT;
    files = {data + "/converted/dragon_vrip.glb", data + "/converted/dragon_vrip.draco.glb"};
  }
  for (const std::string& file : files) {
    const double c0 = cpu_seconds();
    const auto t0 = std::chrono::steady_clock::now();
    pdemesh::Result<pdemesh::ReadResult> read = pdemesh::read_mesh_file(file);
    const double t_read = seconds_since(t0);
    if (!read) {
      std::printf("%s: error [%s] %s\n", file.c_str(), read.error().code.c_str(),
                  read.error().message.c_str());
      continue;
    }
    const double c1 = cpu_seconds();
    const auto t1 = std::chrono::steady_clock::now();
    pdemesh::Result<pdemesh::CleanResult> cleaned = pdemesh::clean_mesh(read->mesh);
    const double t_clean = seconds_since(t1);
    const double c2 = cpu_seconds();
    if (!cleaned) {
      std::printf("%s: clean error [%s]\n", file.c_str(), cleaned.error().code.c_str());
      continue;
    }
    std::printf(
        "bench_io %s: %zu faces -> %zu faces; read %.3f s, clean %.3f s, total %.3f s wall (CPU: read %.3f "
        "s, clean %.3f s); %d repair rounds; peak RSS %ld MB\n",
        file.substr(file.find_last_of('/') + 1).c_str(), read->mesh.faces.size(), cleaned->mesh.faces.size(),
        t_read, t_clean, t_read + t_clean, c1 - c0, c2 - c1, cleaned->report.repair_rounds, peak_rss_mb());
  }
  return 0;
}
