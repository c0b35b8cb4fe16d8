// Benchmark of the level encoder (write_glb): bytes and CPU seconds of one level for every Draco
// speed setting, and uncompressed. Prints figures; never run by the tests.
// Usage: bench_encode LEVEL.glb [REPEATS]   (e.g. a level written by `pdemesh remesh --compression none`)

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "bench/bench_support.h"
#include "core/mesh_io.h"
#include "core/normals.h"

using namespace pdemesh::bench;

int main(int argc, char** argv) {
  using namespace pdemesh;
  if (argc < 2 || !std::filesystem::exists(argv[1])) {
    std::printf("bench_encode: give a level .glb (absent: skipped)\n");
    return 0;
  }
  const int repeats = argc > 2 ? std::max(1, std::atoi(argv[2])) : 3;
  auto read = read_mesh_file(argv[1]);
  if (!read) {
    std::printf("bench_encode: cannot read %s: %s\n", argv[1], read.error().code.c_str());
    return 1;
  }
  TriangleMesh mesh = std::move(read->mesh);
  mesh.normals = compute_vertex_normals(mesh);
  std::printf("%s: %zu vertices, %zu faces (best of %d)\n", argv[1], mesh.positions.size(), mesh.faces.size(),
              repeats);
  for (int speed = -1; speed <= 10; ++speed) {
    WriteOptions options;
    if (speed < 0)
      options.compression = Compression::none;
    else
      options.draco_speed = speed;
    double best = 1e300;
    std::size_t bytes = 0;
    for (int r = 0; r < repeats; ++r) {
      const double c0 = cpu_seconds();
      auto glb = write_glb(std::span<const TriangleMesh>(&mesh, 1), options);
      best = std::min(best, cpu_seconds() - c0);
      if (!glb) {
        std::printf("speed %d: %s\n", speed, glb.error().code.c_str());
        return 1;
      }
      bytes = glb->size();
    }
    if (speed < 0)
      std::printf("uncompressed : %10zu bytes %.4f s cpu\n", bytes, best);
    else
      std::printf("draco speed %2d: %10zu bytes %.4f s cpu\n", speed, bytes, best);
  }
  return 0;
}
