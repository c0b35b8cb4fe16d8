// Encoding of finished levels into files: the one place that knows the output formats and how a
// level's file is named (level_<k>.<ext>). run_pipeline encodes with it, the server names and
// serves the files with it, and `pdemesh download` writes them back under the same names.
//
// Adding a format: a value in OutputFormat, its name/extension/media type below, and its writer
// in encode_level().
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/mesh.h"
#include "core/mesh_io.h"
#include "core/status.h"

namespace pdemesh {

enum class OutputFormat {
  glb,  // glTF 2.0 binary, Draco-compressed by default: what viewers and the web read
  obj,  // Wavefront OBJ text, vertex order kept: what learning pipelines read
  ply,  // binary PLY, vertex order kept: compact and exact (float32) for tools
};

const char* to_string(OutputFormat format);  // "glb", "obj", "ply": also the file extension
std::optional<OutputFormat> output_format_from_string(std::string_view name);
const char* media_type(OutputFormat format);  // the Content-Type the server answers with

// "level_<k>.<ext>"; every writer and reader of OUTDIR and of the job store uses this.
std::string level_file_name(int level, OutputFormat format);
// The level (>= 0) a name like "level_3.obj" stands for, or nullopt; used to recognise files.
std::optional<int> level_from_file_name(std::string_view name, OutputFormat format);

struct EncodeOptions {
  OutputFormat format = OutputFormat::glb;
  WriteOptions glb;  // GLB only: Draco or plain, quantization, normals
};

// One level's file bytes. Errors: the writer's (internal; too_large for a mesh a format cannot
// index); out_of_memory (too_large) when the encoder runs out of memory.
Result<std::vector<std::uint8_t>> encode_level(const TriangleMesh& level_mesh, int level,
                                               const EncodeOptions& options);

}  // namespace pdemesh
