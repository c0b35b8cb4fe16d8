// The OUTDIR layout shared by `pdemesh remesh`, `pdemesh download` and the server's job store:
// level_<k>.glb, manifest.json, report.json. Every file is written to a temporary name in the same
// folder, flushed, and renamed into place, so a reader (or a restart after kill -9) never sees half
// a file.
#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/pipeline.h"

namespace pdemesh {
namespace {

Status write_file_atomically(const std::filesystem::path& path, const void* data, std::size_t size) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    return make_error(ErrorKind::internal, "output_write_failed",
                      "cannot create an output file (" + path.filename().string() + ")");
  }
  const auto* p = static_cast<const char*>(data);
  std::size_t left = size;
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      ::unlink(tmp.c_str());
      return make_error(ErrorKind::internal, "output_write_failed",
                        "cannot write an output file (" + path.filename().string() + ")");
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  // fsync before rename: after a crash the new name must never point at unwritten blocks.
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    ::unlink(tmp.c_str());
    return make_error(ErrorKind::internal, "output_write_failed",
                      "cannot flush an output file (" + path.filename().string() + ")");
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    return make_error(ErrorKind::internal, "output_write_failed",
                      "cannot move an output file into place (" + path.filename().string() + ")");
  }
  return Status::success();
}

std::string level_file_name(int level) { return "level_" + std::to_string(level) + ".glb"; }

// -1 marks "not measured": written as null so consumers can tell it from a real 0.
nlohmann::json figure(double v) { return v < 0 ? nlohmann::json(nullptr) : nlohmann::json(v); }

}  // namespace

std::string manifest_json(const PipelineResult& result) {
  nlohmann::json levels = nlohmann::json::array();
  for (const LevelArtifact& l : result.levels) {
    levels.push_back({{"level", l.level},
                      {"file", level_file_name(l.level)},
                      {"vertices", l.vertices},
                      {"faces", l.faces},
                      {"bytes", l.glb.size()},
                      {"hausdorff_percent", figure(l.hausdorff_percent)},
                      {"rms_percent", figure(l.rms_percent)},
                      {"min_quality", figure(l.min_quality)},
                      {"mean_quality", figure(l.mean_quality)}});
  }
  return nlohmann::json{{"levels", levels}}.dump(2) + "\n";
}

Status write_output_dir(const std::string& out_dir, const PipelineResult& result) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec || !std::filesystem::is_directory(out_dir, ec)) {
    return make_error(ErrorKind::invalid_option, "output_dir_unusable",
                      "the output folder cannot be created");
  }
  const std::filesystem::path dir(out_dir);
  for (const LevelArtifact& l : result.levels) {
    Status s = write_file_atomically(dir / level_file_name(l.level), l.glb.data(), l.glb.size());
    if (!s) return s;
  }
  // The manifest goes last: its presence says every level it lists is complete.
  Status s = write_file_atomically(dir / "report.json", result.report_json.data(),
                                   result.report_json.size());
  if (!s) return s;
  const std::string manifest = manifest_json(result);
  return write_file_atomically(dir / "manifest.json", manifest.data(), manifest.size());
}

}  // namespace pdemesh
