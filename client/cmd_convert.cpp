// `pdemesh convert INPUT OUTPUT.glb [--compression draco|none]`: read, clean, write one GLB.
#include <cstdio>
#include <fstream>
#include <string>

#include "client/cli_util.h"
#include "client/commands.h"
#include "core/clean.h"
#include "core/mesh_io.h"

namespace pdemesh::cli {
namespace {
constexpr const char* kUsage =
    "pdemesh convert INPUT OUTPUT.glb [--compression draco|none] [--quantization BITS] "
    "[--preserve-order] [--no-normals] [--no-clean]";
}  // namespace

int cmd_convert(int argc, char** argv) {
  std::string input, output;
  WriteOptions write_options;
  bool clean = true;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::printf("usage: %s\n", kUsage);
      return 0;
    } else if (arg == "--compression" && i + 1 < argc) {
      const std::string c = argv[++i];
      if (c == "draco") write_options.compression = Compression::draco;
      else if (c == "none") write_options.compression = Compression::none;
      else {
        print_usage_error("--compression must be draco or none", kUsage);
        return 2;
      }
    } else if (arg == "--quantization" && i + 1 < argc) {
      try {
        write_options.position_quantization_bits = std::stoi(argv[++i]);
      } catch (...) {
        print_usage_error("--quantization needs an integer", kUsage);
        return 2;
      }
    } else if (arg == "--preserve-order") {
      write_options.preserve_order = true;
    } else if (arg == "--no-normals") {
      write_options.write_normals = false;
    } else if (arg == "--no-clean") {
      clean = false;
    } else if (!arg.empty() && arg[0] == '-') {
      print_usage_error("unknown option " + arg, kUsage);
      return 2;
    } else if (input.empty()) {
      input = arg;
    } else if (output.empty()) {
      output = arg;
    } else {
      print_usage_error("too many arguments", kUsage);
      return 2;
    }
  }
  if (input.empty() || output.empty()) {
    print_usage_error("INPUT and OUTPUT are required", kUsage);
    return 2;
  }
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
  Result<std::vector<std::uint8_t>> glb = write_glb(std::span<const TriangleMesh>(&mesh, 1), write_options);
  if (!glb) {
    print_error(glb.error());
    return exit_code_for(glb.error());
  }
  std::ofstream out(output, std::ios::binary);
  out.write(reinterpret_cast<const char*>(glb->data()), static_cast<std::streamsize>(glb->size()));
  if (!out) {
    print_error(make_error(ErrorKind::internal, "write_failed", "the output file cannot be written"));
    return 1;
  }
  std::printf("wrote %zu bytes: %zu vertices, %zu faces, compression %s\n", glb->size(),
              mesh.positions.size(), mesh.faces.size(), to_string(write_options.compression));
  return 0;
}

}  // namespace pdemesh::cli
