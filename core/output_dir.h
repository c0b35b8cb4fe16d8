// The OUTDIR layout shared by `pdemesh remesh`, `pdemesh download` and the server's job store:
// one file per level (core/level_encoder.h names them), manifest.json and report.json.
#pragma once

#include <span>
#include <string>

#include "core/pipeline.h"
#include "core/status.h"

namespace pdemesh {

// The manifest document: {"levels": [{level, file, vertices, faces, bytes, hausdorff_percent,
// rms_percent, min_quality, mean_quality}]}; figures not measured are null.
std::string manifest_json(std::span<const LevelArtifact> levels);

// Writes every level's file, report.json and, last, manifest.json (its presence says that every
// level it lists is complete), each atomically (core/atomic_file.h), creating OUTDIR if needed.
// A level's `file` must be a level file name (level_<k>.<ext>): anything else is refused
// (output_bad_file_name), so a name from elsewhere (a server's manifest) cannot leave OUTDIR.
Status write_output_dir(const std::string& out_dir, std::span<const LevelArtifact> levels,
                        const std::string& report_json);
inline Status write_output_dir(const std::string& out_dir, const PipelineResult& result) {
  return write_output_dir(out_dir, result.levels, result.report.to_json());
}

}  // namespace pdemesh
