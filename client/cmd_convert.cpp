// `pdemesh convert INPUT OUTPUT[.glb|.obj|.ply] [--compression draco|none]`: read, clean, write one
// mesh in the format the output's extension names (GLB when it names none of them).
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "client/args.h"
#include "client/cli_util.h"
#include "client/commands.h"
#include "core/atomic_file.h"
#include "core/clean.h"
#include "core/level_encoder.h"
#include "core/mesh_io.h"
#include "core/normals.h"
#include "core/pipeline.h"

namespace pdemesh::cli {
namespace {
constexpr const char* kUsage =
    "pdemesh convert INPUT OUTPUT(.glb|.obj|.ply) [--compression draco|none] [--quantization BITS] "
    "[--preserve-order] [--no-normals] [--no-clean]";
}  // namespace

int cmd_convert(int argc, char** argv) {
  std::vector<std::string> files;
  std::string compression = "draco";
  WriteOptions write_options;
  bool no_clean = false, no_normals = false;
  ArgParser args(kUsage);
  args.value("--compression", "draco|none", &compression, "GLB encoding (default draco)");
  args.integer("--quantization", "BITS", &write_options.position_quantization_bits, kMinQuantizationBits,
               kMaxQuantizationBits, "Draco position bits (default 16)");
  args.flag("--preserve-order", &write_options.preserve_order,
            "keep vertex and face order (Draco sequential, larger)");
  args.flag("--no-normals", &no_normals, "write positions only");
  args.flag("--no-clean", &no_clean, "write the mesh as read (no welding or repair)");
  args.positionals(&files, 2, 2, "INPUT OUTPUT");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (compression == "draco")
    write_options.compression = Compression::draco;
  else if (compression == "none")
    write_options.compression = Compression::none;
  else {
    args.print_usage_error("--compression must be draco or none");
    return kExitUsage;
  }
  write_options.write_normals = !no_normals;
  const bool clean = !no_clean;
  const std::string& input = files[0];
  const std::string& output = files[1];
  Result<ReadResult> read = read_mesh_file(input);
  if (!read) {
    print_error(read.error());
    return exit_code_for(read.error());
  }
  TriangleMesh mesh = std::move(read->mesh);
  if (clean) {
    Result<CleanResult> cleaned = clean_mesh(mesh);
    if (!cleaned) {
      print_error(cleaned.error());
      return exit_code_for(cleaned.error());
    }
    mesh = std::move(cleaned->mesh);
  }
  if (write_options.write_normals && mesh.normals.size() != mesh.positions.size()) {
    mesh.normals = compute_vertex_normals(mesh);
  }
  // The output format from the file's extension: .glb (default), .obj, .ply.
  EncodeOptions encode;
  encode.glb = write_options;
  const std::string extension = std::filesystem::path(output).extension().string();
  if (!extension.empty()) {
    std::string lower = extension.substr(1);
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    encode.format = output_format_from_string(lower).value_or(OutputFormat::glb);
  }
  Result<std::vector<std::uint8_t>> bytes = encode_level(mesh, 0, encode);
  if (!bytes) {
    print_error(bytes.error());
    return exit_code_for(bytes.error());
  }
  if (Status s = write_file_atomic(
          output, std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size()));
      !s) {
    print_error(s.error());
    return kExitFailed;
  }
  std::printf("wrote %zu bytes: %zu vertices, %zu faces, %s%s%s\n", bytes->size(), mesh.positions.size(),
              mesh.faces.size(), to_string(encode.format),
              encode.format == OutputFormat::glb ? ", compression " : "",
              encode.format == OutputFormat::glb ? to_string(write_options.compression) : "");
  return kExitOk;
}

}  // namespace pdemesh::cli
