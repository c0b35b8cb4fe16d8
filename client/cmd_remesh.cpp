// `pdemesh remesh INPUT -o OUTDIR [job options] [--threads N]`: the whole pipeline, locally. Same
// options (proto/job_options.h) and code path as a server job (run_pipeline + write_output_dir),
// so OUTDIR has the same layout as `pdemesh download`.
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

#include "client/args.h"
#include "client/cli_util.h"
#include "client/commands.h"
#include "core/mesh_io.h"
#include "core/output_dir.h"
#include "core/pipeline.h"

namespace pdemesh::cli {
namespace {

constexpr const char* kUsage =
    "pdemesh remesh INPUT -o OUTDIR [--levels L] [--base-faces N] [--fit pde|surface|normal]\n"
    "                [--format glb|obj|ply] [--compression draco|none] [--quantization BITS]\n"
    "                [--threads N] [--no-metrics] [--quiet]";

}  // namespace

int cmd_remesh(int argc, char** argv) {
  std::vector<std::string> inputs;
  std::string out_dir;
  wire::JobOptions job_options;
  int threads = 0;
  bool quiet = false, no_metrics = false;
  ArgParser args(kUsage);
  args.value("--output", "OUTDIR", &out_dir, "folder for level_<k>.<format>, manifest.json, report.json",
             "-o");
  args.job_options(&job_options);
  args.integer("--threads", "N", &threads, 0, 1024, "worker threads (default 0: all cores)");
  args.flag("--no-metrics", &no_metrics, "skip the distance figures (faster; no lost-part check)");
  args.flag("--quiet", &quiet, "no progress on stderr");
  args.epilog("The same options as the service's (GET /v1/options, `pdemesh submit`).");
  args.positionals(&inputs, 1, 1, "INPUT");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (out_dir.empty()) {
    args.print_usage_error("-o OUTDIR is required");
    return kExitUsage;
  }
  if (Status s = job_options.check(); !s) {
    print_error(s.error());
    return exit_code_for(s.error());
  }
  Result<PipelineOptions> pipeline_options = job_options.to_pipeline_options();
  if (!pipeline_options) {
    print_error(pipeline_options.error());
    return exit_code_for(pipeline_options.error());
  }
  PipelineOptions options = std::move(pipeline_options.value());
  options.threads = threads;
  options.compute_metrics = !no_metrics;
  const std::string& input = inputs[0];

  Result<ReadResult> read = read_mesh_file(input);
  if (!read) {
    print_error(read.error());
    return exit_code_for(read.error());
  }

  // Progress on stderr: a redrawn line on a terminal, one line per stage otherwise (logs).
  const bool tty = isatty(STDERR_FILENO) != 0;
  std::string last_stage;
  PipelineContext context;
  context.on_progress = [&](const std::string& stage, double percent) {
    if (quiet) return;
    if (tty) {
      std::fprintf(stderr, "\r%-14s %5.1f%%", stage.c_str(), percent);
      std::fflush(stderr);
    } else if (stage != last_stage) {
      std::fprintf(stderr, "pdemesh: %s (%.0f%%)\n", stage.c_str(), percent);
    }
    last_stage = stage;
  };
  context.on_level_ready = [&](const LevelArtifact& level) {
    if (quiet) return;
    if (tty) std::fprintf(stderr, "\r");
    std::fprintf(stderr, "pdemesh: level %d: %zu vertices, %zu faces, %zu bytes", level.level, level.vertices,
                 level.faces, level.bytes.size());
    if (level.hausdorff_percent >= 0) {
      std::fprintf(stderr, ", hausdorff %.4f%%, rms %.5f%%, min Q %.3f, mean Q %.3f", level.hausdorff_percent,
                   level.rms_percent, level.min_quality, level.mean_quality);
    }
    std::fprintf(stderr, "\n");
  };
  Result<PipelineResult> result =
      run_pipeline(PipelineInput{&read->mesh, &read->appearance}, options, context);
  if (tty && !quiet) std::fprintf(stderr, "\n");
  if (!result) {
    print_error(result.error());
    return exit_code_for(result.error());
  }
  if (Status s = write_output_dir(out_dir, *result); !s) {
    print_error(s.error());
    return exit_code_for(s.error());
  }
  if (!quiet) {
    // A base mesh coarser than the mesh allows is not an error (the levels are right), but the
    // user asked for another size: say why they got this one.
    const DecimationReport& d = result->report.decimation;
    if (!d.target_missed.empty()) {
      std::fprintf(stderr, "pdemesh: note: %s (report.json: decimation.target_missed)\n",
                   d.target_missed.c_str());
    } else if (d.stop_reason == "no_legal_collapse") {
      std::fprintf(
          stderr,
          "pdemesh: note: the base mesh has %zu faces, not the %zu targeted: no further collapse keeps "
          "the topology and the triangle-shape bounds (report.json: decimation.stop_reason)\n",
          d.base_faces, d.target_faces);
    }
    if (const std::optional<ToleranceReport>& t = result->report.tolerance) {
      if (t->met_at_level) {
        std::fprintf(
            stderr,
            "pdemesh: tolerance %g %% met at level %d (Hausdorff %.4f %%): finer levels not written\n",
            t->percent, *t->met_at_level, t->finest_hausdorff_percent);
      } else {
        std::fprintf(
            stderr,
            "pdemesh: note: no level up to --levels %d is within the tolerance %g %%: the finest, level "
            "%d, is at %.4f %% (report.json: tolerance)\n",
            t->finest_level, t->percent, t->finest_level, t->finest_hausdorff_percent);
      }
    }
    std::fprintf(stderr, "pdemesh: wrote %zu levels, manifest.json and report.json to %s\n",
                 result->levels.size(), out_dir.c_str());
  }
  return kExitOk;
}

}  // namespace pdemesh::cli
