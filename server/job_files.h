// What the two job stores (jobs.h embedded, redis_jobs.h over Redis) share about a job's files on
// disk: which of them may be served now, and how a job's events are logged. The embedded store
// keeps one result per job (DATA/jobs/<id>/result, partial/); the Redis store one per attempt
// (DATA/jobs/<id>/attempts/<n>/result, partial/), so that a late duplicate attempt cannot
// overwrite what another one published. What is served from those folders follows one rule.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "proto/wire.h"

namespace pdemesh::server {

// The folders of one job (or of its current attempt).
struct JobFolders {
  std::filesystem::path job;      // DATA/jobs/<id>: the stored upload ("input") is here
  std::filesystem::path result;   // the committed result of a succeeded job
  std::filesystem::path partial;  // the levels (and textures) of a running job, as they come
};

// DATA/jobs/.tmp-<id>: where an upload is staged before its commit (removed at start-up if left).
std::string staging_dir(const std::string& data_dir, const std::string& id);

// A level's file when it can be served now: from the result of a succeeded job, or from partial/
// for a level a running job has announced. nullopt otherwise.
std::optional<std::string> served_level_path(const wire::JobRecord& job, const JobFolders& at, int level);
// One of the job's texture files (only a name the job lists), from result/ or, while it runs,
// partial/; nullopt for any other name.
std::optional<std::string> served_texture_path(const wire::JobRecord& job, const JobFolders& at,
                                               const std::string& file);
// The progressive stream: written with the whole result (it needs every level), so succeeded only.
std::optional<std::string> served_stream_path(const wire::JobRecord& job, const JobFolders& at);
std::optional<std::string> stored_input_path(const JobFolders& at);
std::string stored_manifest(const wire::JobRecord& job, const JobFolders& at);  // empty unless succeeded
std::optional<std::string> stored_report(const wire::JobRecord& job, const JobFolders& at);

// The textures a finished result holds, as its manifest.json lists them.
std::vector<wire::TextureInfo> result_textures(const std::filesystem::path& result_dir);
// When a finished job is deleted (ms since the epoch), 0 while it has not finished.
std::int64_t result_expiry_ms(const wire::JobRecord& job, std::int64_t ttl_seconds);

void remove_tree(const std::filesystem::path& p);  // errors ignored: a folder half gone is retried later
// One structured log line for a job's event; `extra` is more JSON fields ("\"k\":v,...").
void log_job(const wire::JobRecord& r, const std::string& event, const std::string& extra = {});

}  // namespace pdemesh::server
