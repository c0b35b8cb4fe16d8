// Format dispatch for reading and the shared entry points of core/mesh_io.h. The readers live in
// core/io_text.cpp (OBJ/OFF/PLY/STL), core/io_gltf.cpp (glTF/GLB) and core/io_draco.cpp (Draco);
// the GLB writer in core/io_write.cpp.
//
// Error codes (stable): empty_input, unknown_format, gzip_unsupported, input_too_large,
// file_not_found, file_unreadable, too_many_vertices, too_many_faces, decoded_too_large,
// non_finite_position, position_out_of_range, index_out_of_range, no_triangles, obj_parse_error,
// off_bad_header, off_truncated, off_parse_error, off_unsupported_variant, ply_bad_header, ply_truncated,
// ply_parse_error, stl_truncated, stl_parse_error, glb_bad_magic, glb_bad_version,
// glb_chunk_length, glb_truncated, glb_no_json, gltf_json_too_deep, gltf_json_invalid, gltf_bad_version,
// gltf_bad_structure, gltf_bad_reference, gltf_unsupported_extension, accessor_out_of_range,
// accessor_bad_type, count_overflow, buffer_out_of_range, buffer_view_out_of_range,
// gltf_external_uri_denied, gltf_uri_outside_folder, gltf_bad_uri, gltf_bad_data_uri,
// gltf_buffer_missing, gltf_unsupported_mode, gltf_node_cycle, draco_bad_extension,
// draco_bad_buffer_view, draco_decode_failed, draco_not_a_mesh, draco_missing_position,
// image_too_large, images_too_large; glTF 2.0's requirements (issue 17, docs/decisions/gltf_conformance.md):
// glb_chunk_unaligned, glb_bin_chunk_misplaced, glb_duplicate_chunk, glb_length_mismatch,
// gltf_version_syntax, gltf_min_version_above_version, gltf_min_version_unsupported,
// gltf_node_not_a_forest, gltf_scene_node_not_root, gltf_scene_node_repeated, node_rotation_not_unit,
// node_matrix_and_trs, node_matrix_not_trs, accessor_offset_misaligned, accessor_total_offset_misaligned,
// attribute_misaligned, attribute_bad_component_type, accessor_normalized_invalid, buffer_view_bad_stride,
// buffer_view_stride_too_long, buffer_view_stride_not_allowed, buffer_view_shared_without_stride,
// buffer_view_mixed_use, index_primitive_restart, primitive_count_mode_mismatch,
// accessor_sparse_bad_structure, accessor_sparse_count_out_of_range, accessor_sparse_not_increasing,
// accessor_sparse_index_out_of_range. (gltf_sparse_unsupported is no longer given: sparse accessors
// are read.)
// Warning codes (in brackets at the end of Appearance::warnings; the read succeeds): image_corrupt,
// image_format_unsupported, gltf_image_missing, gltf_external_uri_denied, gltf_uri_outside_folder,
// gltf_bad_uri, gltf_bad_data_uri, gltf_bad_material, gltf_bad_reference, gltf_bad_sampler,
// gltf_bad_structure, gltf_texcoord_unsupported, gltf_attribute_count, gltf_extension_ignored,
// accessor_bad_type, accessor_out_of_range, buffer_view_out_of_range, count_overflow,
// attribute_bad_component_type, accessor_normalized_invalid, accessor_sparse_* (a vertex attribute
// other than POSITION that breaks the rule is dropped),
// draco_bad_attribute, draco_bad_extension, obj_external_denied, obj_bad_file_name,
// obj_file_outside_folder, obj_file_missing, obj_material_missing, obj_bad_texcoord,
// off_partial_colors, warnings_truncated.
// Writing: invalid_option, non_finite_position, index_out_of_range, draco_encode_failed,
// output_too_large.
#include <filesystem>
#include <fstream>
#include <string_view>

#include "core/io_formats.h"

namespace pdemesh {

const char* to_string(MeshFormat format) {
  switch (format) {
    case MeshFormat::automatic: return "automatic";
    case MeshFormat::glb: return "glb";
    case MeshFormat::gltf: return "gltf";
    case MeshFormat::drc: return "drc";
    case MeshFormat::obj: return "obj";
    case MeshFormat::ply: return "ply";
    case MeshFormat::off: return "off";
    case MeshFormat::stl: return "stl";
  }
  return "automatic";
}

const char* to_string(Compression compression) {
  return compression == Compression::draco ? "draco" : "none";
}

MeshFormat format_from_extension(const std::string& file_name) {
  std::string ext = std::filesystem::path(file_name).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".glb") return MeshFormat::glb;
  if (ext == ".gltf") return MeshFormat::gltf;
  if (ext == ".drc") return MeshFormat::drc;
  if (ext == ".obj") return MeshFormat::obj;
  if (ext == ".ply") return MeshFormat::ply;
  if (ext == ".off") return MeshFormat::off;
  if (ext == ".stl") return MeshFormat::stl;
  return MeshFormat::automatic;
}

namespace {

bool starts_with(io::Bytes b, std::string_view s) {
  return b.size() >= s.size() && std::equal(s.begin(), s.end(), b.begin(), [](char c, std::uint8_t u) {
           return static_cast<std::uint8_t>(c) == u;
         });
}

// Magic bytes first, then the shape of the text. Only the first 64 KiB of text are looked at.
MeshFormat sniff(io::Bytes bytes) {
  if (starts_with(bytes, "glTF")) return MeshFormat::glb;
  if (starts_with(bytes, "DRACO")) return MeshFormat::drc;
  if (starts_with(bytes, "ply\n") || starts_with(bytes, "ply\r")) return MeshFormat::ply;
  if (io::looks_like_binary_stl(bytes)) return MeshFormat::stl;
  std::size_t i = 0;
  if (starts_with(bytes, "\xEF\xBB\xBF")) i = 3;
  const std::size_t limit = std::min<std::size_t>(bytes.size(), 64 * 1024);
  auto at_line_start = [&](std::size_t k, std::string_view s) {
    return k + s.size() <= bytes.size() && starts_with(bytes.subspan(k), s);
  };
  while (i < limit && std::isspace(bytes[i])) ++i;
  if (i < limit && bytes[i] == '{') return MeshFormat::gltf;
  if (at_line_start(i, "solid")) return MeshFormat::stl;
  // OFF after optional comment lines; OBJ when some line starts with "v ".
  for (std::size_t k = i; k < limit;) {
    while (k < limit && (bytes[k] == ' ' || bytes[k] == '\t' || bytes[k] == '\r' || bytes[k] == '\n')) ++k;
    if (k >= limit) break;
    if (bytes[k] != '#') {
      std::size_t e = k;
      while (e < limit && !std::isspace(bytes[e])) ++e;
      const std::string_view token(reinterpret_cast<const char*>(bytes.data() + k), e - k);
      if (token.size() >= 3 && token.size() <= 6 && token.ends_with("OFF")) return MeshFormat::off;
      break;
    }
    while (k < limit && bytes[k] != '\n' && bytes[k] != '\r') ++k;
  }
  for (std::size_t k = i; k + 2 < limit; ++k) {
    if ((k == 0 || bytes[k - 1] == '\n' || bytes[k - 1] == '\r') && bytes[k] == 'v' &&
        (bytes[k + 1] == ' ' || bytes[k + 1] == '\t')) {
      return MeshFormat::obj;
    }
  }
  return MeshFormat::automatic;
}

}  // namespace

namespace io {

Resource read_resource(const std::string& dir, const std::string& relative_path, std::uint64_t max_bytes) {
  Resource r;
  auto fail = [&](ResourceProblem p) {
    r.problem = p;
    r.bytes.clear();
    return std::move(r);
  };
  if (dir.empty()) return fail(ResourceProblem::denied);
  if (relative_path.empty() || relative_path.find('\0') != std::string::npos)
    return fail(ResourceProblem::bad_path);
  const std::filesystem::path relative(relative_path);
  if (relative.is_absolute() || relative_path[0] == '/' || relative_path[0] == '\\' ||
      relative_path.find('\\') != std::string::npos) {
    return fail(ResourceProblem::outside_folder);
  }
  for (const auto& part : relative) {
    if (part == "..") return fail(ResourceProblem::outside_folder);
  }
  std::error_code ec;
  const std::filesystem::path base = std::filesystem::weakly_canonical(dir, ec);
  if (ec) return fail(ResourceProblem::missing);
  const std::filesystem::path full = std::filesystem::weakly_canonical(base / relative, ec);
  if (ec) return fail(ResourceProblem::missing);
  // Symbolic links may still point outside: compare the resolved paths component by component.
  auto b = base.begin(), f = full.begin();
  for (; b != base.end(); ++b, ++f) {
    if (f == full.end() || *b != *f) return fail(ResourceProblem::outside_folder);
  }
  if (!std::filesystem::is_regular_file(full, ec)) return fail(ResourceProblem::missing);
  const std::uintmax_t size = std::filesystem::file_size(full, ec);
  if (ec) return fail(ResourceProblem::missing);
  if (size > max_bytes) return fail(ResourceProblem::too_large);
  r.bytes.resize(static_cast<std::size_t>(size));
  std::ifstream in(full, std::ios::binary);
  if (!in ||
      (size > 0 && !in.read(reinterpret_cast<char*>(r.bytes.data()), static_cast<std::streamsize>(size)))) {
    return fail(ResourceProblem::missing);
  }
  return r;
}

}  // namespace io

Result<ReadResult> read_mesh(std::span<const std::uint8_t> bytes, const ReadOptions& options) {
  if (bytes.empty()) return io::invalid("empty_input", "the input is empty");
  if (bytes.size() > options.limits.max_input_bytes) {
    return io::too_large("input_too_large", "the input is larger than the configured limit");
  }
  MeshFormat format = options.format;
  if (format == MeshFormat::automatic) format = sniff(bytes);
  if (format == MeshFormat::automatic) {
    if (starts_with(bytes, "\x1f\x8b")) {
      return io::unsupported("gzip_unsupported", "gzip-compressed input is not supported; unpack it first");
    }
    return io::unsupported("unknown_format", "the input is not a recognised mesh format");
  }
  switch (format) {
    case MeshFormat::obj: return io::read_obj(bytes, options);
    case MeshFormat::off: return io::read_off(bytes, options);
    case MeshFormat::ply: return io::read_ply(bytes, options);
    case MeshFormat::stl: return io::read_stl(bytes, options.limits);
    case MeshFormat::glb: return io::read_gltf(bytes, true, options);
    case MeshFormat::gltf: return io::read_gltf(bytes, false, options);
    case MeshFormat::drc: return io::read_drc(bytes, options);
    case MeshFormat::automatic: break;
  }
  return io::unsupported("unknown_format", "the input is not a recognised mesh format");
}

Result<ReadResult> read_mesh_file(const std::string& path, ReadOptions options) {
  std::error_code ec;
  const std::filesystem::path file(path);
  if (!std::filesystem::is_regular_file(file, ec)) {
    return io::invalid("file_not_found", "the input file does not exist or is not a regular file");
  }
  const std::uintmax_t size = std::filesystem::file_size(file, ec);
  if (ec) return io::invalid("file_unreadable", "the input file cannot be read");
  if (size > options.limits.max_input_bytes) {
    return io::too_large("input_too_large", "the input file is larger than the configured limit");
  }
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  std::ifstream in(file, std::ios::binary);
  if (!in ||
      (size > 0 && !in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size)))) {
    return io::invalid("file_unreadable", "the input file cannot be read");
  }
  if (options.resource_dir.empty()) {
    options.resource_dir = std::filesystem::absolute(file, ec).parent_path().string();
  }
  if (options.format == MeshFormat::automatic && !bytes.empty() && sniff(bytes) == MeshFormat::automatic) {
    options.format = format_from_extension(path);
  }
  return read_mesh(bytes, options);
}

}  // namespace pdemesh
