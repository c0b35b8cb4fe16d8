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

std::string texture_file_name(std::string_view role, std::string_view media_type) {
  return "texture_" + std::string(role) + (media_type == "image/jpeg" ? ".jpg" : ".png");
}

bool is_texture_file_name(std::string_view name) {
  constexpr std::string_view prefix = "texture_";
  if (name.size() < prefix.size() + 1 + 4 || name.substr(0, prefix.size()) != prefix) return false;
  const std::string_view ext = name.substr(name.size() - 4);
  if (ext != ".png" && ext != ".jpg") return false;
  const std::string_view role = name.substr(prefix.size(), name.size() - prefix.size() - 4);
  if (role.empty() || role.size() > 64) return false;
  for (char c : role) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_')) return false;
  }
  return true;
}

const char* texture_media_type(std::string_view name) {
  if (!is_texture_file_name(name)) return nullptr;
  return name.substr(name.size() - 4) == ".png" ? "image/png" : "image/jpeg";
}

Result<std::vector<std::uint8_t>> encode_level(const TriangleMesh& level_mesh, int level,
                                               const EncodeOptions& options) {
  return encode_level(level_mesh, level, LevelAppearance{}, options);
}

Result<std::vector<std::uint8_t>> encode_level(const TriangleMesh& level_mesh, int level,
                                               const LevelAppearance& appearance,
                                               const EncodeOptions& options) {
  if (options.format != OutputFormat::glb && (appearance.uv || appearance.tangents || appearance.colors)) {
    return make_error(ErrorKind::invalid_option, "appearance_needs_glb",
                      std::string("UVs, tangents and colours need the glb format; ") +
                          to_string(options.format) +
                          " levels keep the nested vertex order, which a mesh split at chart seams breaks");
  }
  try {
    const std::string comment = "pdemesh level " + std::to_string(level);
    switch (options.format) {
      case OutputFormat::glb:
        // Every GLB level gets a material, default_material() when there is none: glTF's own
        // default (metallic 1) renders almost black in viewers without an environment map.
        return write_level_glb(level_mesh, appearance, options.glb);
      case OutputFormat::obj: return write_obj(level_mesh, comment);
      case OutputFormat::ply: return write_ply(level_mesh, comment);
    }
    return make_error(ErrorKind::internal, "encode_failed", "unknown output format");
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "out_of_memory", "out of memory while encoding a level");
  }
}

}  // namespace pdemesh
