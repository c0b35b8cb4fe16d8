#include "proto/wire.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <nlohmann/json.hpp>

namespace pdemesh::wire {
namespace {

using nlohmann::json;

json nullable_time(std::int64_t ms) { return ms > 0 ? json(format_time(ms)) : json(nullptr); }

json problem_object(const Problem& p) {
  json j = {{"type", problem_type(p.code)},
            {"title", status_title(p.status)},
            {"status", p.status},
            {"code", p.code},
            {"detail", p.detail}};
  if (!p.instance.empty()) j["instance"] = p.instance;
  if (p.limit) j["limit"] = *p.limit;
  if (p.retry_after) j["retry_after"] = *p.retry_after;
  if (!p.issues.empty()) j["issues"] = p.issues;
  return j;
}

json options_object(const JobOptions& o) { return json::parse(o.to_json()); }

json level_object(const LevelInfo& l) {
  return {{"level", l.level}, {"vertices", l.vertices}, {"faces", l.faces}, {"bytes", l.bytes}};
}

json texture_object(const TextureInfo& t) {
  return {{"file", t.file}, {"media_type", t.media_type}, {"role", t.role}, {"bytes", t.bytes}};
}

std::vector<TextureInfo> textures_from(const json& list) {
  std::vector<TextureInfo> out;
  if (!list.is_array()) return out;
  for (const json& t : list) {
    if (!t.is_object() || !t.contains("file") || !t["file"].is_string()) continue;
    TextureInfo info;
    info.file = t["file"].get<std::string>();
    const char* type = texture_media_type(info.file);
    if (!type || t.value("media_type", "") != type) continue;
    info.media_type = type;
    info.role = t.contains("role") && t["role"].is_string() ? t["role"].get<std::string>() : "";
    info.bytes = t.contains("bytes") && t["bytes"].is_number_unsigned() ? t["bytes"].get<std::uint64_t>() : 0;
    if (std::any_of(out.begin(), out.end(), [&](const TextureInfo& o) { return o.file == info.file; }))
      continue;
    out.push_back(std::move(info));
  }
  return out;
}

}  // namespace

const char* to_string(JobStatus status) {
  switch (status) {
    case JobStatus::queued: return "queued";
    case JobStatus::running: return "running";
    case JobStatus::succeeded: return "succeeded";
    case JobStatus::failed: return "failed";
    case JobStatus::canceled: return "canceled";
  }
  return "failed";
}

std::optional<JobStatus> job_status_from_string(const std::string& text) {
  for (JobStatus s : {JobStatus::queued, JobStatus::running, JobStatus::succeeded, JobStatus::failed,
                      JobStatus::canceled}) {
    if (text == to_string(s)) return s;
  }
  return std::nullopt;
}

bool is_terminal(JobStatus status) {
  return status == JobStatus::succeeded || status == JobStatus::failed || status == JobStatus::canceled;
}

int http_status(const Error& error) {
  switch (error.kind) {
    case ErrorKind::invalid_input: return 422;
    case ErrorKind::unsupported:
      // The media type itself is unknown -> 415; a known format using a feature we lack -> 422.
      return error.code.find("format") != std::string::npos ||
                     error.code.find("media_type") != std::string::npos
                 ? 415
                 : 422;
    case ErrorKind::too_large: return 413;
    case ErrorKind::invalid_option: return 400;
    case ErrorKind::cannot_process: return 422;
    case ErrorKind::canceled: return 409;
    case ErrorKind::internal: return error.code == "insufficient_storage" ? 507 : 500;
  }
  return 500;
}

const char* status_title(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 404: return "Not Found";
    case 408: return "Request Timeout";
    case 405: return "Method Not Allowed";
    case 409: return "Conflict";
    case 411: return "Length Required";
    case 413: return "Content Too Large";
    case 415: return "Unsupported Media Type";
    case 416: return "Range Not Satisfiable";
    case 422: return "Unprocessable Content";
    case 429: return "Too Many Requests";
    case 500: return "Internal Server Error";
    case 503: return "Service Unavailable";
    case 507: return "Insufficient Storage";
    default: return "Error";
  }
}

std::string problem_type(const std::string& code) { return "urn:pdemesh:problem:" + code; }

Problem problem_from_error(const Error& error, const std::string& instance) {
  Problem p;
  p.status = http_status(error);
  p.code = error.code;
  p.detail = error.message;
  p.instance = instance;
  return p;
}

std::string problem_json(const Problem& problem) { return problem_object(problem).dump(); }

std::string job_path(const std::string& id) { return "/v1/jobs/" + id; }
std::string level_url(const std::string& id, int level) {
  return job_path(id) + "/levels/" + std::to_string(level);
}
std::string texture_url(const std::string& id, const std::string& file) {
  return job_path(id) + "/levels/" + file;
}
std::string input_url(const std::string& id) { return job_path(id) + "/input"; }

const char* input_media_type(const std::string& format) {
  if (format == "glb") return "model/gltf-binary";
  if (format == "gltf") return "model/gltf+json";
  if (format == "obj") return "model/obj";
  if (format == "stl") return "model/stl";
  // PLY, OFF and Draco have no registered media type.
  return "application/octet-stream";
}

std::vector<TextureInfo> textures_from_json(const std::string& array_json) {
  return textures_from(json::parse(array_json, nullptr, false));
}

std::string format_time(std::int64_t unix_ms) {
  const std::time_t secs = static_cast<std::time_t>(unix_ms / 1000);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1,
                tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(unix_ms % 1000));
  return buf;
}

std::optional<ErrorKind> error_kind_from_string(const std::string& text) {
  for (ErrorKind k :
       {ErrorKind::invalid_input, ErrorKind::unsupported, ErrorKind::too_large, ErrorKind::invalid_option,
        ErrorKind::cannot_process, ErrorKind::canceled, ErrorKind::internal}) {
    if (text == to_string(k)) return k;
  }
  return std::nullopt;
}

std::string error_to_json(const Error& error) {
  return json{{"kind", to_string(error.kind)}, {"code", error.code}, {"message", error.message}}.dump();
}

std::optional<Error> error_from_json(const std::string& text) {
  json j = json::parse(text, nullptr, false);
  if (!j.is_object() || !j.contains("code") || !j["code"].is_string()) return std::nullopt;
  Error e;
  e.kind = error_kind_from_string(j.value("kind", "internal")).value_or(ErrorKind::internal);
  e.code = j["code"].get<std::string>();
  e.message = j.value("message", "");
  return e;
}

std::string job_public_json(const JobRecord& job, const std::string& manifest_json,
                            std::int64_t expires_at_ms) {
  const std::string self = job_path(job.id);
  json j = {
      {"id", job.id},
      {"status", to_string(job.status)},
      {"stage", job.stage.empty() ? json(nullptr) : json(job.stage)},
      {"progress", std::round(job.progress * 10) / 10},
      {"levels_ready", job.levels.size()},
      {"options", options_object(job.options)},
      {"input",
       {{"bytes", job.input_bytes},
        {"sha256", job.input_sha256},
        {"format", job.input_format},
        {"vertices", job.input_vertices},
        {"faces", job.input_faces}}},
      {"attempts", job.attempts},
      {"timings", {{"run_seconds", job.run_seconds}, {"pipeline_seconds", job.pipeline_seconds}}},
      {"created_at", nullable_time(job.created_at_ms)},
      {"started_at", nullable_time(job.started_at_ms)},
      {"finished_at", nullable_time(job.finished_at_ms)},
      {"expires_at", nullable_time(expires_at_ms)},
      {"error", job.error ? problem_object(problem_from_error(*job.error, self)) : json(nullptr)},
      {"links",
       {{"self", self},
        {"events", self + "/events"},
        {"manifest", self + "/manifest"},
        {"report", self + "/report"},
        {"input", input_url(job.id)}}},
  };
  if (!manifest_json.empty()) {
    json m = json::parse(manifest_json, nullptr, false);
    if (m.is_object()) j["manifest"] = std::move(m);
  }
  return j.dump();
}

std::string public_manifest_json(const JobRecord& job, const std::string& stored_manifest_json) {
  json levels = json::array();
  bool complete = false;
  if (!stored_manifest_json.empty()) {
    json m = json::parse(stored_manifest_json, nullptr, false);
    if (m.is_object() && m.contains("levels") && m["levels"].is_array()) {
      complete = true;
      for (json l : m["levels"]) {
        if (!l.is_object() || !l.contains("level") || !l["level"].is_number_integer()) continue;
        l["url"] = level_url(job.id, l["level"].get<int>());
        levels.push_back(std::move(l));
      }
    }
  }
  std::vector<TextureInfo> listed = job.textures;
  if (!complete) {
    for (const LevelInfo& l : job.levels) {
      json o = level_object(l);
      o["url"] = level_url(job.id, l.level);
      o["file"] = level_file_name(l.level, job.options.format());
      levels.push_back(std::move(o));
    }
  } else {
    listed =
        textures_from(json::parse(stored_manifest_json, nullptr, false).value("textures", json::array()));
  }
  json textures = json::array();
  for (const TextureInfo& t : listed) {
    json o = texture_object(t);
    o["url"] = texture_url(job.id, t.file);
    textures.push_back(std::move(o));
  }
  // The stream once the job has succeeded (the stored manifest names it): its URL beside the file.
  json stream = nullptr;
  if (complete) {
    json m = json::parse(stored_manifest_json, nullptr, false);
    if (m.contains("stream") && m["stream"].is_object() && m["stream"].contains("file")) {
      stream = m["stream"];
      stream["url"] = job_path(job.id) + "/stream";
    }
  }
  return json{{"job", job.id},        {"status", to_string(job.status)},
              {"complete", complete}, {"levels", levels},
              {"textures", textures}, {"stream", stream}}
      .dump();
}

std::string job_store_json(const JobRecord& job) {
  json levels = json::array();
  for (const LevelInfo& l : job.levels) levels.push_back(level_object(l));
  json textures = json::array();
  for (const TextureInfo& t : job.textures) textures.push_back(texture_object(t));
  json j = {{"format", 1},
            {"id", job.id},
            {"status", to_string(job.status)},
            {"stage", job.stage},
            {"progress", job.progress},
            {"levels", levels},
            {"textures", textures},
            {"options", options_object(job.options)},
            {"input_bytes", job.input_bytes},
            {"input_sha256", job.input_sha256},
            {"input_format", job.input_format},
            {"input_vertices", job.input_vertices},
            {"input_faces", job.input_faces},
            {"created_at_ms", job.created_at_ms},
            {"started_at_ms", job.started_at_ms},
            {"finished_at_ms", job.finished_at_ms},
            {"attempts", job.attempts},
            {"run_seconds", job.run_seconds},
            {"pipeline_seconds", job.pipeline_seconds},
            {"owner", job.owner},
            {"idempotency_key", job.idempotency_key},
            {"test_hook", job.test_hook}};
  if (job.error) j["error"] = json::parse(error_to_json(*job.error));
  return j.dump(2);
}

Result<JobRecord> job_from_store_json(const std::string& text) {
  const Error bad =
      make_error(ErrorKind::internal, "job_state_corrupt", "a stored job state could not be read");
  json j = json::parse(text, nullptr, false);
  if (!j.is_object()) return bad;
  try {
    JobRecord r;
    r.id = j.at("id").get<std::string>();
    const auto status = job_status_from_string(j.at("status").get<std::string>());
    if (!status) return bad;
    r.status = *status;
    r.stage = j.value("stage", "");
    r.progress = j.value("progress", 0.0);
    for (const json& l : j.value("levels", json::array())) {
      r.levels.push_back({l.at("level").get<int>(), l.at("vertices").get<std::uint64_t>(),
                          l.at("faces").get<std::uint64_t>(), l.at("bytes").get<std::uint64_t>()});
    }
    // Records of older versions have no textures.
    r.textures = textures_from(j.value("textures", json::array()));
    // Options missing in records of older versions take their defaults.
    Result<JobOptions> options = job_options_from_json(j.at("options").dump());
    if (!options) return bad;
    r.options = std::move(options.value());
    r.input_bytes = j.value("input_bytes", std::uint64_t{0});
    r.input_sha256 = j.value("input_sha256", "");
    r.input_format = j.value("input_format", "");
    r.input_vertices = j.value("input_vertices", std::uint64_t{0});
    r.input_faces = j.value("input_faces", std::uint64_t{0});
    r.created_at_ms = j.value("created_at_ms", std::int64_t{0});
    r.started_at_ms = j.value("started_at_ms", std::int64_t{0});
    r.finished_at_ms = j.value("finished_at_ms", std::int64_t{0});
    r.attempts = j.value("attempts", 0);
    r.run_seconds = j.value("run_seconds", 0.0);
    r.pipeline_seconds = j.value("pipeline_seconds", 0.0);
    r.owner = j.value("owner", "");
    r.idempotency_key = j.value("idempotency_key", "");
    r.test_hook = j.value("test_hook", "");
    if (j.contains("error") && j["error"].is_object()) r.error = error_from_json(j["error"].dump());
    return r;
  } catch (const json::exception&) {
    return bad;
  }
}

}  // namespace pdemesh::wire
