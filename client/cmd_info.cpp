// `pdemesh info INPUT [--json]`: reads and cleans a mesh and reports what it is and what cleaning
// did. The JSON keys are a stable contract (later tools and tests parse them). The headline topology
// (components, boundary_loops, genus, non-manifold counts) is that of the welded mesh as found,
// with SOURCES.md's definitions; "repaired" describes the mesh the pipeline actually uses.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/args.h"
#include "client/cli_util.h"
#include "client/commands.h"
#include "core/clean.h"
#include "core/mesh_info.h"
#include "core/mesh_io.h"

namespace pdemesh::cli {
namespace {

constexpr const char* kUsage = "pdemesh info INPUT [--json] [--weld-tolerance REL]";

}  // namespace

int cmd_info(int argc, char** argv) {
  std::vector<std::string> inputs;
  bool json = false;
  std::string weld_tolerance;
  CleanOptions clean_options;
  ArgParser args(kUsage);
  args.flag("--json", &json, "machine-readable output (keys are a stable contract)");
  args.value("--weld-tolerance", "REL", &weld_tolerance,
             "weld vertices closer than REL x the bounding-box diagonal (default 0: identical positions)");
  args.positionals(&inputs, 1, 1, "INPUT");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (!weld_tolerance.empty()) {
    char* end = nullptr;
    clean_options.weld_tolerance = std::strtod(weld_tolerance.c_str(), &end);
    if (!end || *end || !(clean_options.weld_tolerance >= 0) ||
        !std::isfinite(clean_options.weld_tolerance)) {
      args.print_usage_error("--weld-tolerance needs a number >= 0");
      return kExitUsage;
    }
  }
  const std::string& input = inputs[0];
  Result<ReadResult> read = read_mesh_file(input);
  if (!read) {
    print_error(read.error());
    return exit_code_for(read.error());
  }
  Result<CleanResult> cleaned = clean_mesh(read->mesh, clean_options);
  if (!cleaned) {
    print_error(cleaned.error());
    return exit_code_for(cleaned.error());
  }
  const CleanReport& r = cleaned->report;
  const MeshTopology& in = cleaned->input_topology;
  const MeshTopology& out = cleaned->topology;
  if (json) {
    nlohmann::json j = nlohmann::json::parse(mesh_info_json(*cleaned));
    j["format"] = to_string(read->format);
    j["primitives"] = read->primitives;
    std::cout << j.dump(2) << "\n";
    return kExitOk;
  }
  std::printf("format            %s (%zu primitive%s)\n", to_string(read->format), read->primitives,
              read->primitives == 1 ? "" : "s");
  std::printf("raw               %zu vertices, %zu faces\n", r.raw_vertices, r.raw_faces);
  std::printf("as indexed        %zu faces without a repeated index\n",
              r.raw_faces - r.raw_repeated_index_faces);
  std::printf("welded            %zu vertices, %zu faces\n", in.vertices, in.faces);
  std::printf("components        %zu\n", in.components);
  std::printf("boundary loops    %zu\n", in.boundary_loops);
  if (in.genus)
    std::printf("genus             %d\n", *in.genus);
  else
    std::printf("genus             n/a (non-manifold)\n");
  std::printf("non-manifold      %zu edges, %zu vertices\n", r.non_manifold_edges, r.non_manifold_vertices);
  std::printf("removed           %zu degenerate, %zu duplicate faces, %zu unreferenced vertices\n",
              r.degenerate_faces_removed, r.duplicate_faces_removed, r.unreferenced_vertices_removed);
  std::printf("zero-area faces   %zu (kept)\n", r.zero_area_faces);
  std::printf("bbox              [%g %g %g] - [%g %g %g], diagonal %g\n", in.bbox_min.x, in.bbox_min.y,
              in.bbox_min.z, in.bbox_max.x, in.bbox_max.y, in.bbox_max.z, in.bbox_diagonal);
  std::printf("repaired          %zu vertices (%zu split), %zu faces, %zu components, %zu loops, genus ",
              out.vertices, r.vertices_split, out.faces, out.components, out.boundary_loops);
  if (out.genus)
    std::printf("%d\n", *out.genus);
  else
    std::printf("n/a\n");
  return kExitOk;
}

}  // namespace pdemesh::cli
