// libFuzzer target: a tiny mesh through every stage of run_pipeline (clean, decimate, layout,
// parameterize, PDE patches or surface fit, resample, bake, encode, metrics). The whole input is
// read as a mesh (any format, sniffed, at most kMaxFaces faces so one run stays well under the
// timeout); its last byte picks the options, so the seeds are plain small mesh files. Refusals
// (cannot_process: no valid layout, and the like) are fine; crashes, leaks, UB and internal
// errors are findings.
#include <algorithm>

#include "core/pipeline.h"
#include "tests/fuzz/fuzz_support.h"

using namespace pdemesh;

namespace {

constexpr std::uint64_t kMaxFaces = 400;

PipelineOptions options_from(std::uint8_t b) {
  PipelineOptions o;
  o.threads = 1;
  o.levels = b % 3;                                     // 0..2
  o.base_faces = (b >> 2 & 1) ? 0 : 4 << (b >> 3 & 3);  // automatic, or 4..32
  o.fit = (b >> 5 & 1) ? Fit::pde : Fit::surface;
  o.output.format = (b >> 6) == 1 ? OutputFormat::obj : (b >> 6) == 2 ? OutputFormat::ply : OutputFormat::glb;
  o.output.glb.compression = (b >> 6) == 3 ? Compression::none : Compression::draco;
  o.compute_metrics = (b & 0x80) == 0 || (b & 3) != 0;
  o.appearance.texture_size = kMinTextureSize;
  // Edge-graph layout paths (the large-mesh route) for some inputs, exact geodesics for the rest.
  o.geodesic_face_limit = (b & 0x18) == 0x18 ? 1 : 0;
  return o;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  ReadOptions read_options;
  read_options.limits.max_faces = kMaxFaces;
  read_options.limits.max_vertices = 3 * kMaxFaces;
  read_options.limits.image.max_pixels = 256 * 256;
  Result<ReadResult> read = read_mesh(fuzz::bytes(data, size), read_options);
  if (!read) return 0;
  const PipelineOptions options = options_from(data[size - 1]);
  PDEMESH_FUZZ_CHECK(validate(options).ok());
  PipelineContext context;
  Result<PipelineResult> run = run_pipeline({&read->mesh, &read->appearance}, options, context);
  if (!run) {
    if (run.error().kind == ErrorKind::internal)
      std::fprintf(stderr, "internal error %s: %s\n", run.error().code.c_str(), run.error().message.c_str());
    fuzz::check_error(run.error());
    PDEMESH_FUZZ_CHECK(run.error().kind != ErrorKind::internal);
    return 0;
  }
  PDEMESH_FUZZ_CHECK(!run->levels.empty() &&
                     run->levels.size() <= static_cast<std::size_t>(options.levels) + 1);
  for (const LevelArtifact& level : run->levels) PDEMESH_FUZZ_CHECK(!level.bytes.empty() && level.faces > 0);
  return 0;
}
