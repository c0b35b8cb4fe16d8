#include "core/level_encoder.h"

#include <charconv>
#include <new>
#include <span>

namespace pdemesh {

const char* to_string(OutputFormat format) {
  switch (format) {
    case OutputFormat::glb: return "glb";
    case OutputFormat::obj: return "obj";
    case OutputFormat::ply: return "ply";
  }
  return "glb";
}

std::optional<OutputFormat> output_format_from_string(std::string_view name) {
  for (OutputFormat f : {OutputFormat::glb, OutputFormat::obj, OutputFormat::ply}) {
    if (name == to_string(f)) return f;
  }
  return std::nullopt;
}

const char* media_type(OutputFormat format) {
  switch (format) {
    case OutputFormat::glb: return "model/gltf-binary";
    case OutputFormat::obj: return "model/obj";
    // No registered media type for PLY; the one tools send for it.
    case OutputFormat::ply: return "application/octet-stream";
  }
  return "application/octet-stream";
}

std::string level_file_name(int level, OutputFormat format) {
  return "level_" + std::to_string(level) + "." + to_string(format);
}

std::optional<int> level_from_file_name(std::string_view name, OutputFormat format) {
  constexpr std::string_view prefix = "level_";
  const std::string suffix = std::string(".") + to_string(format);
  if (name.size() <= prefix.size() + suffix.size() || name.substr(0, prefix.size()) != prefix ||
      name.substr(name.size() - suffix.size()) != suffix) {
    return std::nullopt;
  }
  const std::string_view digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  if (digits.empty() || digits.size() > 3 || (digits.size() > 1 && digits[0] == '0')) return std::nullopt;
  int level = 0;
  const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), level);
  if (r.ec != std::errc() || r.ptr != digits.data() + digits.size()) return std::nullopt;
  return level;
}

Result<std::vector<std::uint8_t>> encode_level(const TriangleMesh& level_mesh, int level,
                                               const EncodeOptions& options) {
  try {
    const std::string comment = "pdemesh level " + std::to_string(level);
    switch (options.format) {
      case OutputFormat::glb:
        return write_glb(std::span<const TriangleMesh>(&level_mesh, 1), options.glb);
      case OutputFormat::obj:
        return write_obj(level_mesh, comment);
      case OutputFormat::ply:
        return write_ply(level_mesh, comment);
    }
    return make_error(ErrorKind::internal, "encode_failed", "unknown output format");
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "out_of_memory", "out of memory while encoding a level");
  }
}

}  // namespace pdemesh
