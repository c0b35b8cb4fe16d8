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
// rms_percent, min_quality, mean_quality, stream_end}], "textures": [{file, media_type, role,
// bytes}], "stream": {file, bytes} or null}; figures not measured are null; "textures" is [] for a
// job without baking; stream_end (the stream's byte count that completes the level) is null
// without a stream.
std::string manifest_json(std::span<const LevelArtifact> levels, std::span<const SharedFile> textures = {},
                          const StreamArtifact* stream = nullptr);

// Writes every texture, every level's file, report.json and, last, manifest.json (its presence
// says that every file it lists is complete), each atomically (core/atomic_file.h), creating
// OUTDIR if needed. A level's `file` must be a level file name (level_<k>.<ext>) and a texture's a
// texture file name (is_texture_file_name, its media type the one the name says), each listed
// once: anything else is refused before any file is written (output_bad_file_name), so a name
// from elsewhere (a server's manifest) cannot leave OUTDIR.
// stream: written as its file (kStreamFileName only) before the manifest; nullptr or an empty
// file name: none.
Status write_output_dir(const std::string& out_dir, std::span<const LevelArtifact> levels,
                        std::span<const SharedFile> textures, const std::string& report_json,
                        const StreamArtifact* stream = nullptr);
inline Status write_output_dir(const std::string& out_dir, std::span<const LevelArtifact> levels,
                               const std::string& report_json) {
  return write_output_dir(out_dir, levels, {}, report_json);
}
inline Status write_output_dir(const std::string& out_dir, const PipelineResult& result) {
  return write_output_dir(out_dir, result.levels, result.textures, result.report.to_json(), &result.stream);
}

}  // namespace pdemesh
