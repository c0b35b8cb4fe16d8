// Real-mesh patches for the parameterization tests and benchmark: disks grown on a surface, their
// boundary split into three sides, as the layout stage would hand them over. Header-only and free
// of GoogleTest so bench/ can use it too.
#pragma once

#include <algorithm>
#include <cstdint>
#include <queue>
#include <random>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/clean.h"
#include "core/mesh_io.h"
#include "core/patch.h"

namespace pdemesh::test {

inline Result<TriangleMesh> load_clean_mesh(const std::string& path) {
  auto raw = read_mesh_file(path);
  if (!raw.ok()) return raw.error();
  auto clean = clean_mesh(raw->mesh);
  if (!clean.ok()) return clean.error();
  return std::move(clean->mesh);
}

// Grows `count` disks of about `target_faces` faces from random seed faces, nearest face centroids
// first (a geodesic-ish disk). A face joins only if the region stays a disk with a simple boundary:
// it shares one edge and brings a new vertex, or shares two edges (fills a notch). The boundary is
// cut into three sides at thirds of its vertex count. Seeds whose growth stalls are skipped.
inline std::vector<PatchDisk> grow_disks(const TriangleMesh& mesh, int count, std::size_t target_faces,
                                         unsigned seed) {
  const std::size_t nf = mesh.faces.size();
  auto key = [](VertexId a, VertexId b) { return (std::uint64_t{a} << 32) | b; };
  std::unordered_map<std::uint64_t, FaceId> half_edge;
  half_edge.reserve(nf * 3);
  for (std::size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      half_edge[key(mesh.faces[f][k], mesh.faces[f][(k + 1) % 3])] = static_cast<FaceId>(f);
    }
  }
  auto twin = [&](FaceId f, int k) -> FaceId {
    const auto it = half_edge.find(key(mesh.faces[f][(k + 1) % 3], mesh.faces[f][k]));
    return it == half_edge.end() ? kInvalidId : it->second;
  };
  auto centroid = [&](FaceId f) {
    const Triangle& t = mesh.faces[f];
    return (mesh.positions[t[0]] + mesh.positions[t[1]] + mesh.positions[t[2]]) / 3.0;
  };

  std::vector<PatchDisk> disks;
  std::mt19937 rng(seed);
  std::uniform_int_distribution<std::size_t> pick(0, nf - 1);
  std::vector<int> face_stamp(nf, -1), vertex_stamp(mesh.positions.size(), -1);
  for (int attempt = 0; attempt < count * 4 && static_cast<int>(disks.size()) < count; ++attempt) {
    const FaceId start = static_cast<FaceId>(pick(rng));
    const Vec3 origin = centroid(start);
    std::vector<FaceId> region;
    using Item = std::pair<double, FaceId>;
    std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
    queue.push({0.0, start});
    while (!queue.empty() && region.size() < target_faces) {
      const FaceId f = queue.top().second;
      queue.pop();
      if (face_stamp[f] == attempt) continue;
      int shared = 0, free_corner = -1;
      for (int k = 0; k < 3; ++k) {
        const FaceId g = twin(f, k);
        if (g != kInvalidId && face_stamp[g] == attempt) ++shared;
      }
      for (int k = 0; k < 3; ++k) {
        if (vertex_stamp[mesh.faces[f][k]] != attempt) free_corner = k;
      }
      const bool ok = region.empty() || (shared == 1 && free_corner >= 0) || shared == 2;
      if (!ok) continue;
      face_stamp[f] = attempt;
      region.push_back(f);
      for (VertexId v : mesh.faces[f]) vertex_stamp[v] = attempt;
      for (int k = 0; k < 3; ++k) {
        const FaceId g = twin(f, k);
        if (g != kInvalidId && face_stamp[g] != attempt) {
          queue.push({distance(centroid(g), origin), g});
        }
      }
    }
    if (region.size() < target_faces) continue;

    PatchDisk disk;
    std::unordered_map<VertexId, VertexId> local;
    auto local_id = [&](VertexId v) {
      const auto [it, inserted] = local.emplace(v, static_cast<VertexId>(disk.positions.size()));
      if (inserted) {
        disk.positions.push_back(mesh.positions[v]);
        disk.source_vertex.push_back(v);
      }
      return it->second;
    };
    std::unordered_map<VertexId, VertexId> next;  // boundary: local vertex -> next along the loop
    bool simple = true;
    for (FaceId f : region) {
      const Triangle& t = mesh.faces[f];
      disk.faces.push_back({local_id(t[0]), local_id(t[1]), local_id(t[2])});
      for (int k = 0; k < 3; ++k) {
        const FaceId g = twin(f, k);
        if (g == kInvalidId || face_stamp[g] != attempt) {
          simple &= next.emplace(local_id(t[k]), local_id(t[(k + 1) % 3])).second;
        }
      }
    }
    if (!simple || next.size() < 6) continue;
    std::vector<VertexId> loop = {next.begin()->first};
    while (loop.size() <= next.size()) {
      const VertexId v = next.at(loop.back());
      if (v == loop.front()) break;
      loop.push_back(v);
    }
    if (loop.size() != next.size()) continue;  // more than one boundary loop: not a disk
    const std::size_t l = loop.size();
    const std::size_t cut[4] = {0, l / 3, (2 * l) / 3, l};
    for (int s = 0; s < 3; ++s) {
      for (std::size_t i = cut[s]; i <= cut[s + 1]; ++i) disk.sides[s].push_back(loop[i % l]);
    }
    disks.push_back(std::move(disk));
  }
  return disks;
}

}  // namespace pdemesh::test
