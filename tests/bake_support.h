// A real mesh taken through the geometry stages the way run_pipeline does for `--fit surface`
// (clean, decimate with the improved base, layout, parameterize, resample), keeping what the
// baker needs that run_pipeline does not return: the layout and the parameterizations.
// Header-only (bake_test and bench_bake share it).
#pragma once

#include <algorithm>
#include <array>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/clean.h"
#include "core/decimate.h"
#include "core/layout.h"
#include "core/mesh_io.h"
#include "core/parameter_triangle.h"
#include "core/parameterize.h"
#include "core/resample.h"

namespace pdemesh::test {

struct RealLevels {
  TriangleMesh original;  // cleaned
  TriangleMesh base;
  PatchLayout layout;
  std::vector<PatchParameterization> params;
  ResampleResult levels;
};

inline Result<RealLevels> build_real_levels(const std::string& path, std::size_t base_faces, int levels) {
  Result<ReadResult> read = read_mesh_file(path);
  if (!read) return read.error();
  Result<CleanResult> clean = clean_mesh(read->mesh);
  if (!clean) return clean.error();
  RealLevels out;
  out.original = std::move(clean->mesh);
  DecimateOptions dopt;
  dopt.target_faces = base_faces;
  dopt.flip_between_levels = true;
  dopt.move_within_trees = true;
  Result<DecimateResult> dec = decimate(out.original, dopt);
  if (!dec) return dec.error();
  out.base = dec->base_mesh;
  LayoutInput in;
  in.original = &out.original;
  for (const Triangle& f : dec->base_mesh.faces)
    in.base_faces.push_back(
        {dec->base_to_original[f[0]], dec->base_to_original[f[1]], dec->base_to_original[f[2]]});
  in.collapsed_into = dec->collapsed_into;
  Result<PatchLayout> layout = build_layout(in);
  if (!layout) return layout.error();
  out.layout = std::move(layout.value());
  for (const PatchDisk& disk : out.layout.patches) {
    Result<PatchParameterization> p = parameterize_patch(disk);
    if (!p) return p.error();
    out.params.push_back(std::move(p.value()));
  }
  std::map<std::pair<VertexId, VertexId>, std::uint32_t> path_of_edge;
  for (std::uint32_t p = 0; p < out.layout.paths.size(); ++p)
    path_of_edge[{out.layout.paths[p].base_a, out.layout.paths[p].base_b}] = p;
  const std::vector<VertexId>& to_original = dec->base_to_original;
  LevelEvaluator ev;
  ev.vertex = [&](VertexId b) { return out.base.positions[b]; };
  ev.edge = [&](VertexId a, VertexId b, double t) {
    VertexId oa = to_original[a], ob = to_original[b];
    const bool reversed = oa > ob;
    if (reversed) std::swap(oa, ob);
    const LayoutPath& path = out.layout.paths.at(path_of_edge.at({oa, ob}));
    const double s = reversed ? 1.0 - t : t;
    const auto& f = path.arc_fraction;
    std::size_t hi = static_cast<std::size_t>(std::upper_bound(f.begin(), f.end(), s) - f.begin());
    const auto& P = out.layout.cut_mesh.positions;
    if (hi == 0) return P[path.vertices.front()];
    if (hi >= f.size()) return P[path.vertices.back()];
    const double span = f[hi] - f[hi - 1];
    const double w = span > 0 ? (s - f[hi - 1]) / span : 0.0;
    return P[path.vertices[hi - 1]] * (1.0 - w) + P[path.vertices[hi]] * w;
  };
  ev.interior = [&](FaceId f, const std::array<double, 3>& bary) {
    return out.params[f].locate(parameter_triangle::from_barycentric(bary)).position;
  };
  ResampleOptions ro;
  ro.levels = levels;
  Result<ResampleResult> r = resample_levels(out.base.positions.size(), out.base.faces, ev, ro);
  if (!r) return r.error();
  out.levels = std::move(r.value());
  return out;
}

}  // namespace pdemesh::test
