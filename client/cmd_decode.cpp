// `pdemesh decode STREAM [--level K] -o OUTPUT(.glb|.obj|.ply)`: one level of a progressive stream
// (levels.pdms, core/stream.h) as a mesh file; the level's faces and vertex order are the
// pipeline's (OBJ and PLY keep them), its positions those the stream carries.
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "client/args.h"
#include "client/cli_util.h"
#include "client/commands.h"
#include "core/atomic_file.h"
#include "core/level_encoder.h"
#include "core/normals.h"
#include "core/stream.h"

namespace pdemesh::cli {
namespace {

constexpr const char* kUsage = "pdemesh decode STREAM [--level K] -o OUTPUT(.glb|.obj|.ply)";
constexpr std::uintmax_t kMaxStreamBytes = std::uintmax_t{1} << 31;

}  // namespace

int cmd_decode(int argc, char** argv) {
  std::vector<std::string> inputs;
  std::string output;
  int level = -1;
  ArgParser args(kUsage);
  args.value("--output", "OUTPUT", &output, "the mesh file to write (format by extension, glb by default)",
             "-o");
  args.integer("--level", "K", &level, 0, 10, "level to decode (default: the finest the stream holds)");
  args.epilog("A stream cut short decodes to the last level it holds completely.");
  args.positionals(&inputs, 1, 1, "STREAM");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (output.empty()) {
    args.print_usage_error("-o OUTPUT is required");
    return kExitUsage;
  }
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(inputs[0], ec);
  if (ec) {
    print_error("stream_unreadable", "cannot read " + inputs[0]);
    return kExitUsage;
  }
  if (size > kMaxStreamBytes) {
    print_error("stream_too_large", "the stream is larger than 2 GiB");
    return kExitUsage;
  }
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  std::ifstream in(inputs[0], std::ios::binary);
  if (!in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()))) {
    print_error("stream_unreadable", "cannot read " + inputs[0]);
    return kExitUsage;
  }
  Result<DecodedStream> decoded = decode_stream(bytes, level);
  if (!decoded) {
    print_error(decoded.error());
    return exit_code_for(decoded.error());
  }
  const int available = static_cast<int>(decoded->levels.size()) - 1;
  if (level >= 0 && level > available) {
    print_error("stream_level_unavailable",
                "level " + std::to_string(level) + " is not in the stream: it holds levels 0 to " +
                    std::to_string(available) +
                    (available < decoded->info.levels ? " (it is cut short)" : ""));
    return kExitUsage;
  }
  TriangleMesh& mesh = decoded->levels.back();
  EncodeOptions encode;
  const std::string extension = std::filesystem::path(output).extension().string();
  if (!extension.empty()) {
    std::string lower = extension.substr(1);
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    encode.format = output_format_from_string(lower).value_or(OutputFormat::glb);
  }
  if (encode.format == OutputFormat::glb) mesh.normals = compute_vertex_normals(mesh);
  Result<std::vector<std::uint8_t>> file = encode_level(mesh, available, encode);
  if (!file) {
    print_error(file.error());
    return exit_code_for(file.error());
  }
  if (Status s = write_file_atomic(
          output, std::string_view(reinterpret_cast<const char*>(file->data()), file->size()));
      !s) {
    print_error(s.error());
    return kExitFailed;
  }
  std::printf("level %d of %d: %zu vertices, %zu faces, %zu of %zu stream bytes; wrote %zu bytes (%s)\n",
              available, decoded->info.levels, mesh.vertex_count(), mesh.face_count(),
              decoded->level_end.back(), bytes.size(), file->size(), to_string(encode.format));
  return kExitOk;
}

}  // namespace pdemesh::cli
