// The OUTDIR layout shared by `pdemesh remesh`, `pdemesh download` and the server's job store:
// one file per level (core/level_encoder.h names them), the texture files every level of a
// textured job refers to (texture_<role>.png|jpg), manifest.json and report.json.
#pragma once

#include <span>
#include <string>

#include "core/pipeline.h"
#include "core/status.h"

namespace pdemesh {

// The manifest document: {"levels": [{level, file, vertices, faces, bytes, hausdorff_percent,
// rms_percent, min_quality, mean_quality}], "textures": [{file, media_type, role, bytes}]};
// figures not measured are null; "textures" is [] for a job without baking.
std::string manifest_json(std::span<const LevelArtifact> levels, std::span<const SharedFile> textures = {});

// Writes every texture, every level's file, report.json and, last, manifest.json (its presence
// says that every file it lists is complete), each atomically (core/atomic_file.h), creating
// OUTDIR if needed. A level's `file` must be a level file name (level_<k>.<ext>) and a texture's a
// texture file name (is_texture_file_name, its media type the one the name says), each listed
// once: anything else is refused before any file is written (output_bad_file_name), so a name
// from elsewhere (a server's manifest) cannot leave OUTDIR.
Status write_output_dir(const std::string& out_dir, std::span<const LevelArtifact> levels,
                        std::span<const SharedFile> textures, const std::string& report_json);
inline Status write_output_dir(const std::string& out_dir, std::span<const LevelArtifact> levels,
                               const std::string& report_json) {
  return write_output_dir(out_dir, levels, {}, report_json);
}
inline Status write_output_dir(const std::string& out_dir, const PipelineResult& result) {
  return write_output_dir(out_dir, result.levels, result.textures, result.report.to_json());
}

}  // namespace pdemesh
