// `pdemesh geodesic INPUT --source V [--targets a,b,c] [--method auto|windows|front] [--json]`:
// exact geodesic distances and shortest paths (core/geodesic.h) from one vertex, for users and for
// independent checks. Vertex ids are those of the cleaned mesh, which are the file's own when
// cleaning changes nothing (a note on stderr says when it did). With targets the windows method
// stops once they are settled; `--method front` propagates over the whole mesh instead and reads
// the targets from it (the two methods check each other).
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/args.h"
#include "client/cli_util.h"
#include "client/commands.h"
#include "core/clean.h"
#include "core/geodesic.h"
#include "core/mesh_io.h"

namespace pdemesh::cli {
namespace {

constexpr const char* kUsage =
    "pdemesh geodesic INPUT --source V [--targets a,b,c] [--method auto|windows|front] [--json]";

bool parse_id(const std::string& text, VertexId& out) {
  unsigned long long v = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || v >= kInvalidId) return false;
  out = static_cast<VertexId>(v);
  return true;
}

bool parse_ids(const std::string& text, std::vector<VertexId>& out) {
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = text.find(',', start);
    const std::string part =
        text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    VertexId v;
    if (!parse_id(part, v)) return false;
    out.push_back(v);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return !out.empty();
}

}  // namespace

int cmd_geodesic(int argc, char** argv) {
  std::vector<std::string> inputs;
  bool json = false;
  std::string source_text, targets_text, method_text = "auto";
  ArgParser args(kUsage);
  args.value("--source", "V", &source_text, "source vertex id (of the cleaned mesh)");
  args.value("--targets", "a,b,c", &targets_text, "target vertex ids; without them, every vertex");
  args.value("--method", "auto|windows|front", &method_text,
             "exact method (auto: front for a whole-mesh propagation, windows with targets)");
  args.flag("--json", &json, "machine-readable output");
  args.positionals(&inputs, 1, 1, "INPUT");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  VertexId source = 0;
  std::vector<VertexId> targets;
  GeodesicMethod method = GeodesicMethod::automatic;
  if (source_text.empty()) {
    args.print_usage_error("no --source vertex");
    return kExitUsage;
  }
  if (!parse_id(source_text, source)) {
    args.print_usage_error("--source needs a vertex id");
    return kExitUsage;
  }
  if (!targets_text.empty() && !parse_ids(targets_text, targets)) {
    args.print_usage_error("--targets needs comma-separated vertex ids");
    return kExitUsage;
  }
  if (method_text == "auto")
    method = GeodesicMethod::automatic;
  else if (method_text == "windows")
    method = GeodesicMethod::windows;
  else if (method_text == "front")
    method = GeodesicMethod::front;
  else {
    args.print_usage_error("--method must be auto, windows or front");
    return kExitUsage;
  }
  const std::string& input = inputs[0];
  Result<ReadResult> read = read_mesh_file(input);
  if (!read) {
    print_error(read.error());
    return exit_code_for(read.error());
  }
  Result<CleanResult> cleaned = clean_mesh(read->mesh);
  if (!cleaned) {
    print_error(cleaned.error());
    return exit_code_for(cleaned.error());
  }
  const TriangleMesh& mesh = cleaned->mesh;
  if (mesh.positions != read->mesh.positions)
    std::fprintf(stderr, "pdemesh: note: cleaning renumbered vertices; ids refer to the cleaned mesh\n");

  const auto t0 = std::chrono::steady_clock::now();
  GeodesicSolver solver(mesh);
  GeodesicOptions options;
  options.method = method;
  // The front method has no early stop: it propagates over the whole mesh, and the targets are
  // read from that.
  if (method != GeodesicMethod::front) {
    options.targets = targets;
  } else {
    for (VertexId t : targets) {
      if (t >= mesh.positions.size()) {
        const Error e =
            make_error(ErrorKind::invalid_option, "geodesic_bad_target", "a target vertex does not exist");
        print_error(e);
        return exit_code_for(e);
      }
    }
  }
  Result<GeodesicResult> run = solver.propagate(source, options);
  if (!run) {
    print_error(run.error());
    return exit_code_for(run.error());
  }
  struct Row {
    VertexId vertex;
    double distance;
    double path_length;
    std::size_t path_points;
  };
  std::vector<Row> rows;
  for (VertexId t : targets) {
    Row row{t, run->distance[t], NAN, 0};
    Result<std::vector<SurfacePoint>> path = solver.trace_path(t);
    if (path) {
      row.path_length = path_length(mesh, *path);
      row.path_points = path->size();
    } else if (path.error().code != "geodesic_unreachable") {
      print_error(path.error());
      return exit_code_for(path.error());
    }
    rows.push_back(row);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  auto number = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  if (json) {
    nlohmann::json j;
    j["source"] = source;
    j["targets"] = nlohmann::json::array();
    for (const Row& r : rows)
      j["targets"].push_back({{"vertex", r.vertex},
                              {"distance", number(r.distance)},
                              {"path_length", number(r.path_length)},
                              {"path_points", r.path_points}});
    j["seconds"] = seconds;
    // Beyond the keys: the mesh and the work done, for performance checks.
    j["vertices"] = mesh.positions.size();
    j["faces"] = mesh.faces.size();
    j["stop_reason"] = run->stop_reason;
    j["method"] = run->method;
    j["windows_created"] = run->windows_created;
    j["windows_peak"] = run->windows_peak;
    std::printf("%s\n", j.dump(2).c_str());
    return kExitOk;
  }
  std::printf("source %u: %zu vertices, %zu faces; %s method, %s after %zu windows (at most %zu alive)\n",
              source, mesh.positions.size(), mesh.faces.size(), run->method.c_str(), run->stop_reason.c_str(),
              run->windows_created, run->windows_peak);
  if (rows.empty()) {
    double farthest = 0;
    std::size_t reached = 0;
    for (double d : run->distance)
      if (std::isfinite(d)) ++reached, farthest = std::max(farthest, d);
    std::printf("reached %zu vertices, farthest at distance %.9g\n", reached, farthest);
  }
  for (const Row& r : rows) {
    if (!std::isfinite(r.distance)) {
      std::printf("target %u: unreachable\n", r.vertex);
      continue;
    }
    std::printf("target %u: distance %.12g, path length %.12g, %zu path points\n", r.vertex, r.distance,
                r.path_length, r.path_points);
  }
  std::printf("%.3f s\n", seconds);
  return kExitOk;
}

}  // namespace pdemesh::cli
