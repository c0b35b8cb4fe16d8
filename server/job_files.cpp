#include "server/job_files.h"

#include <algorithm>
#include <nlohmann/json.hpp>

#include "core/level_encoder.h"
#include "core/stream.h"
#include "server/util.h"

namespace pdemesh::server {

namespace fs = std::filesystem;
using wire::JobRecord;
using wire::JobStatus;

namespace {

// A regular file itself, not a link to one: the folders are the service's own, and a link there
// would be somebody's attempt to have the service serve another file.
std::optional<std::string> if_regular_file(const fs::path& p) {
  std::error_code ec;
  if (!fs::is_regular_file(fs::symlink_status(p, ec))) return std::nullopt;
  return p.string();
}

}  // namespace

std::string staging_dir(const std::string& data_dir, const std::string& id) {
  return (fs::path(data_dir) / "jobs" / (".tmp-" + id)).string();
}

std::optional<std::string> served_level_path(const JobRecord& job, const JobFolders& at, int level) {
  const std::string name = level_file_name(level, job.options.format());
  if (job.status == JobStatus::succeeded) return if_regular_file(at.result / name);
  if (job.status == JobStatus::running &&
      std::any_of(job.levels.begin(), job.levels.end(), [&](const auto& l) { return l.level == level; }))
    return if_regular_file(at.partial / name);
  return std::nullopt;
}

std::optional<std::string> served_texture_path(const JobRecord& job, const JobFolders& at,
                                               const std::string& file) {
  if (!is_texture_file_name(file)) return std::nullopt;
  if (std::none_of(job.textures.begin(), job.textures.end(),
                   [&](const wire::TextureInfo& t) { return t.file == file; }))
    return std::nullopt;
  if (job.status == JobStatus::succeeded) return if_regular_file(at.result / file);
  if (job.status == JobStatus::running) return if_regular_file(at.partial / file);
  return std::nullopt;
}

std::optional<std::string> served_stream_path(const JobRecord& job, const JobFolders& at) {
  if (job.status != JobStatus::succeeded) return std::nullopt;
  return if_regular_file(at.result / kStreamFileName);
}

std::optional<std::string> stored_input_path(const JobFolders& at) {
  return if_regular_file(at.job / "input");
}

std::string stored_manifest(const JobRecord& job, const JobFolders& at) {
  if (job.status != JobStatus::succeeded) return {};
  return read_file((at.result / "manifest.json").string(), 16 << 20).value_or("");
}

std::optional<std::string> stored_report(const JobRecord& job, const JobFolders& at) {
  if (job.status != JobStatus::succeeded) return std::nullopt;
  return read_file((at.result / "report.json").string(), 64 << 20);
}

std::vector<wire::TextureInfo> result_textures(const fs::path& result_dir) {
  const auto text = read_file((result_dir / "manifest.json").string(), 16 << 20);
  if (!text) return {};
  const nlohmann::json m = nlohmann::json::parse(*text, nullptr, false);
  if (!m.is_object() || !m.contains("textures")) return {};
  return wire::textures_from_json(m["textures"].dump());
}

std::int64_t result_expiry_ms(const JobRecord& job, std::int64_t ttl_seconds) {
  if (!wire::is_terminal(job.status) || job.finished_at_ms == 0) return 0;
  return job.finished_at_ms + ttl_seconds * 1000;
}

void remove_tree(const fs::path& p) {
  std::error_code ec;
  fs::remove_all(p, ec);
}

void log_job(const JobRecord& r, const std::string& event, const std::string& extra) {
  std::string fields = "\"job\":" + json_string(r.id) + ",\"event\":" + json_string(event) +
                       ",\"status\":" + json_string(wire::to_string(r.status)) +
                       ",\"attempts\":" + std::to_string(r.attempts);
  if (r.error) fields += ",\"code\":" + json_string(r.error->code);
  if (!extra.empty()) fields += "," + extra;
  log_line("job", fields);
}

}  // namespace pdemesh::server
