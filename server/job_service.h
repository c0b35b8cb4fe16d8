// The job service the HTTP layer talks to (server/http_api.cpp): uploads, queries, cancel, change
// notification and the figures of /readyz and /metrics. Two implementations:
//   - JobManager (server/jobs.h): the embedded single process, the default; state in DATA/jobs.
//   - RedisJobService (server/redis_jobs.h): state, queue and events in Redis, blobs in DATA (a
//     folder every node mounts), so any API node serves any job and any worker runs it.
// The HTTP layer cannot tell them apart; that is the point of the interface.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>

#include "core/status.h"
#include "proto/wire.h"

namespace pdemesh::server {

struct ServiceOptions {
  std::string data_dir = "./pdemesh-data";        // job store root
  int workers = 2;                                // concurrent job processes
  int queue_size = 32;                            // queued jobs accepted beyond the running ones
  std::uint64_t max_upload_bytes = 256ull << 20;  // request body limit (413 above)
  double job_timeout_seconds = 900;               // wall clock per worker run
  std::uint64_t job_memory_bytes = 8ull << 30;    // address-space limit per worker process
  double validate_timeout_seconds = 30;           // wall clock of the upload check
  int max_validations = 4;                        // upload checks running at once (each is a process)
  int max_active_uploads = 0;                     // large uploads read and validated at once (0 = CPUs)
  std::int64_t result_ttl_seconds = 86400;        // finished jobs are deleted this long after the end
  int max_attempts = 2;                           // runs interrupted by a server stop before failing
  int job_threads = 1;                            // pipeline threads per job (workers x threads <= cores)
  int job_nice = 0;                               // added to job processes' niceness (load.md)
  bool test_hooks = false;                        // honour X-Pdemesh-Test-Hook (tests only)
};

// Counters for /metrics (per process; Prometheus sums them over the nodes of a cluster).
struct ServiceMetrics {
  std::atomic<std::uint64_t> bytes_in{0};
  std::atomic<std::uint64_t> bytes_out{0};
  std::atomic<std::uint64_t> jobs_created{0};
  std::atomic<std::uint64_t> uploads_rejected{0};
  std::atomic<std::uint64_t> worker_crashes{0};
  std::atomic<std::uint64_t> worker_timeouts{0};
};

struct UploadInfo {
  std::string format;
  std::uint64_t vertices = 0;
  std::uint64_t faces = 0;
};

class JobService {
 public:
  virtual ~JobService() = default;

  // ---- uploads: reserve a queue slot, stream the body to a staging folder, validate, commit ----
  // A reservation counts against the queue bound from the moment it is made, so twenty concurrent
  // uploads cannot overshoot the queue.
  virtual bool try_reserve() = 0;
  virtual void release_reservation() = 0;
  // Staging folder for one upload; removed later if abandoned.
  virtual std::string staging_dir(const std::string& id) const = 0;
  virtual Result<UploadInfo> validate_upload(const std::string& input_path, const std::string& test_hook) = 0;
  // Moves the staging folder into place and queues the job (consumes the reservation). The error
  // code "store_unavailable" means nothing was accepted and a retry may succeed (HTTP 503).
  virtual Status commit(wire::JobRecord record) = 0;
  virtual void discard_staging(const std::string& id) = 0;

  // ---- queries (owner must match; a mismatch looks exactly like a missing job) ----
  virtual std::optional<wire::JobRecord> get(const std::string& id, const std::string& owner) const = 0;
  virtual std::optional<std::string> find_idempotent(const std::string& owner,
                                                     const std::string& key) const = 0;
  // Path of a level's file when it can be served now (succeeded: the result, running: partial).
  virtual std::optional<std::string> level_path(const wire::JobRecord& job, int level) const = 0;
  // Path of one of the job's texture files when it can be served now (a name the job lists);
  // nullopt for any other name.
  virtual std::optional<std::string> texture_path(const wire::JobRecord& job,
                                                  const std::string& file) const = 0;
  // Path of the job's progressive stream (levels.pdms) once it has succeeded; nullopt before.
  virtual std::optional<std::string> stream_path(const wire::JobRecord& job) const = 0;
  // Path of the upload as stored (kept until the job is deleted or expires).
  virtual std::optional<std::string> input_path(const wire::JobRecord& job) const = 0;
  virtual std::string stored_manifest(const wire::JobRecord& job) const = 0;
  virtual std::optional<std::string> stored_report(const wire::JobRecord& job) const = 0;
  virtual std::int64_t expires_at_ms(const wire::JobRecord& job) const = 0;

  // DELETE: cancels a queued/running job (returns it), or deletes a finished one (nullopt).
  enum class DeleteOutcome { canceled, deleted, not_found };
  virtual DeleteOutcome cancel_or_delete(const std::string& id, const std::string& owner,
                                         wire::JobRecord* after) = 0;

  // Blocks until some job changed after `version` or timeout; returns the current version.
  virtual std::uint64_t wait_change(std::uint64_t version, double timeout_seconds) const = 0;
  virtual std::uint64_t version() const = 0;

  // ---- state for /readyz and /metrics ----
  struct Snapshot {
    std::map<std::string, std::uint64_t> jobs_by_status;
    std::size_t queue_depth = 0;
    std::size_t reserved = 0;
    int busy_workers = 0;
    std::map<std::string, std::pair<double, std::uint64_t>> stage_seconds;  // sum, count
    double run_seconds_sum = 0;
    double pipeline_seconds_sum = 0;
    std::uint64_t runs = 0;
  };
  virtual Snapshot snapshot() const = 0;
  virtual bool accepting() const = 0;
  virtual bool stopping() const = 0;  // stop() was called: long-lived responses (SSE) should end
  virtual int retry_after_seconds() const = 0;
  // Why nothing can be accepted right now when the cause is the backing store (Redis unreachable),
  // as an error with a stable code; nullopt otherwise (a full queue is not this).
  virtual std::optional<Error> unavailable() const { return std::nullopt; }

  virtual ServiceMetrics& metrics() = 0;
  virtual const ServiceOptions& options() const = 0;
};

}  // namespace pdemesh::server
