// Wire conversion of the remeshing service (proto/openapi.yaml is the contract, this is its C++
// side): the job document, RFC 9457 problem objects, and the one mapping from an Error to an HTTP
// status. The server and the CLI client both use it, so they cannot disagree about the format.
//
// Kept free of heavy headers: JSON goes in and out as strings.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "proto/job_options.h"

namespace pdemesh::wire {

enum class JobStatus { queued, running, succeeded, failed, canceled };
const char* to_string(JobStatus status);
std::optional<JobStatus> job_status_from_string(const std::string& text);
// succeeded, failed and canceled never change again.
bool is_terminal(JobStatus status);

// One finished level as the job reports it while it runs (the manifest adds error figures).
struct LevelInfo {
  int level = 0;
  std::uint64_t vertices = 0;
  std::uint64_t faces = 0;
  std::uint64_t bytes = 0;
};

// A texture file every level of the job refers to (core/pipeline.h SharedFile, without the bytes):
// announced by the worker before the first level, served next to the levels.
struct TextureInfo {
  std::string file;        // texture_<role>.png|jpg (core/level_encoder.h is_texture_file_name)
  std::string media_type;  // "image/png" or "image/jpeg"
  std::string role;        // "base_color", "orm", "emissive", "normal_level_<k>"
  std::uint64_t bytes = 0;
  bool operator==(const TextureInfo&) const = default;
};
// The entries of a JSON array [{file, media_type, role, bytes}] (a worker's event, a manifest) that
// name a valid texture file with the media type its name says; anything else is dropped, so a name
// from there never becomes a path outside the job.
std::vector<TextureInfo> textures_from_json(const std::string& array_json);

// Everything the job store keeps about a job (state.json). `owner`, `idempotency_*` and
// `test_hook` are internal and never appear in the public job document.
struct JobRecord {
  std::string id;  // 32 lowercase hex digits (128 random bits)
  JobStatus status = JobStatus::queued;
  std::string stage;                  // pipeline stage of the last progress report; empty before the start
  double progress = 0;                // 0..100
  std::vector<LevelInfo> levels;      // levels ready so far, coarse to fine
  std::vector<TextureInfo> textures;  // textures stored so far (all before the first level)
  JobOptions options;                 // proto/job_options.h
  std::uint64_t input_bytes = 0;
  std::string input_sha256;  // hex digest of the upload as stored
  std::string input_format;  // as detected by the reader, e.g. "glb"
  std::uint64_t input_vertices = 0;
  std::uint64_t input_faces = 0;
  std::int64_t created_at_ms = 0;  // Unix epoch milliseconds; 0 = not yet
  std::int64_t started_at_ms = 0;
  std::int64_t finished_at_ms = 0;
  int attempts = 0;             // worker runs started (a restart during a run re-runs it)
  double run_seconds = 0;       // wall time of the last worker process, spawn to exit
  double pipeline_seconds = 0;  // time inside run_pipeline, as the worker measured it
  std::optional<Error> error;   // set when failed (and canceled: why)
  std::string owner;            // SHA-256 of the bearer token that created it; empty = open
  std::string idempotency_key;
  std::string test_hook;  // only with --enable-test-hooks: "crash", "sleep=MS", "hang"
};

// RFC 9457 problem details, plus the stable `code` and the optional extension members the API
// documents (limit for 413, retry_after for 503, issues for 422).
struct Problem {
  int status = 500;
  std::string code;
  std::string detail;
  std::string instance;  // the request path
  std::optional<std::uint64_t> limit;
  std::optional<int> retry_after;
  std::vector<std::string> issues;
};

// The HTTP status for an error from core or the server (the single mapping; see openapi.yaml).
int http_status(const Error& error);
// Short human title of an HTTP status ("Unprocessable Content").
const char* status_title(int status);
Problem problem_from_error(const Error& error, const std::string& instance = {});
std::string problem_json(const Problem& problem);
// The `type` URI of a problem code.
std::string problem_type(const std::string& code);

inline constexpr const char* kProblemContentType = "application/problem+json";

// Public job document (GET /v1/jobs/{id}). `manifest_json` (the stored manifest with urls) is
// embedded when non-empty; `expires_at_ms` 0 = not scheduled.
std::string job_public_json(const JobRecord& job, const std::string& manifest_json,
                            std::int64_t expires_at_ms);
// Full record for the job store; round-trips through job_from_store_json.
std::string job_store_json(const JobRecord& job);
Result<JobRecord> job_from_store_json(const std::string& text);

// The public manifest: the pipeline's manifest.json with a `url` per level and per texture, plus
// `job` and `complete`. Without a finished manifest it lists the levels and textures ready so far.
std::string public_manifest_json(const JobRecord& job, const std::string& stored_manifest_json);

std::string job_path(const std::string& id);  // "/v1/jobs/<id>"
std::string level_url(const std::string& id, int level);
// "/v1/jobs/<id>/levels/<file>": beside the levels, so that a level's relative URI resolves there.
std::string texture_url(const std::string& id, const std::string& file);
std::string input_url(const std::string& id);  // "/v1/jobs/<id>/input": the upload as stored
// The media type the upload is served with, from the format the reader detected ("glb" ->
// model/gltf-binary, "gltf" -> model/gltf+json, "obj" -> model/obj, "stl" -> model/stl, others
// application/octet-stream).
const char* input_media_type(const std::string& format);
inline constexpr const char* kOptionsPath = "/v1/options";

// RFC 3339 UTC with milliseconds, e.g. "2026-12-12T01:07:13.123Z".
std::string format_time(std::int64_t unix_ms);
// Error <-> the JSON object {kind, code, message} (worker reports, state.json).
std::string error_to_json(const Error& error);
std::optional<Error> error_from_json(const std::string& text);
std::optional<ErrorKind> error_kind_from_string(const std::string& text);

}  // namespace pdemesh::wire
