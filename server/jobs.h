// The job store and queue: jobs live in DATA/jobs/<id>/ (input, job.json, state.json, partial/,
// result/; a baking job's textures sit beside its levels in both), every state change is written
// atomically, and open() recovers whatever a kill -9 left: queued jobs are queued again,
// interrupted runs are re-run (or failed once they used up their attempts), half-written uploads
// and results are removed. Nothing stays "running".
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "core/status.h"
#include "proto/wire.h"
#include "server/worker.h"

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
  std::int64_t result_ttl_seconds = 86400;        // finished jobs are deleted this long after the end
  int max_attempts = 2;                           // runs interrupted by a server stop before failing
  int job_threads = 1;                            // pipeline threads per job (workers x threads <= cores)
  bool test_hooks = false;                        // honour X-Pdemesh-Test-Hook (tests only)
};

// Counters for /metrics.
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

class JobManager {
 public:
  explicit JobManager(ServiceOptions options);
  ~JobManager();
  JobManager(const JobManager&) = delete;
  JobManager& operator=(const JobManager&) = delete;

  Status open();  // creates/scans the store and recovers; call once before start()
  void start();   // worker and janitor threads
  void stop();    // stops accepting work, stops running children, joins threads

  // ---- uploads: reserve a queue slot, stream the body to a staging folder, validate, commit ----
  // A reservation counts against the queue bound from the moment it is made, so twenty concurrent
  // uploads cannot overshoot the queue.
  bool try_reserve();
  void release_reservation();
  // Staging folder for one upload (DATA/jobs/.tmp-<id>); removed at the next open() if abandoned.
  std::string staging_dir(const std::string& id) const;
  Result<UploadInfo> validate_upload(const std::string& input_path, const std::string& test_hook);
  // Moves the staging folder into place and queues the job (consumes the reservation).
  Status commit(wire::JobRecord record);
  void discard_staging(const std::string& id);

  // ---- queries (owner must match; a mismatch looks exactly like a missing job) ----
  std::optional<wire::JobRecord> get(const std::string& id, const std::string& owner) const;
  std::optional<std::string> find_idempotent(const std::string& owner, const std::string& key) const;
  // Path of a level's GLB when it can be served now (succeeded: result/, running: partial/).
  std::optional<std::string> level_path(const wire::JobRecord& job, int level) const;
  // Path of one of the job's texture files when it can be served now (a name the job lists, from
  // result/ or, while it runs, partial/); nullopt for any other name.
  std::optional<std::string> texture_path(const wire::JobRecord& job, const std::string& file) const;
  // Path of the upload as stored (kept until the job is deleted or expires).
  std::optional<std::string> input_path(const wire::JobRecord& job) const;
  std::string stored_manifest(const wire::JobRecord& job) const;
  std::optional<std::string> stored_report(const wire::JobRecord& job) const;
  std::int64_t expires_at_ms(const wire::JobRecord& job) const;

  // DELETE: cancels a queued/running job (returns it), or deletes a finished one (nullopt).
  enum class DeleteOutcome { canceled, deleted, not_found };
  DeleteOutcome cancel_or_delete(const std::string& id, const std::string& owner, wire::JobRecord* after);

  // Blocks until the job changed after `version` or timeout; returns the current version.
  std::uint64_t wait_change(std::uint64_t version, double timeout_seconds) const;
  std::uint64_t version() const;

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
  Snapshot snapshot() const;
  bool accepting() const;
  bool stopping() const;  // stop() was called: long-lived responses (SSE) should end
  int retry_after_seconds() const;

  ServiceMetrics& metrics() { return metrics_; }
  const ServiceOptions& options() const { return options_; }

 private:
  struct Job {
    wire::JobRecord record;
    bool cancel_requested = false;
  };

  std::string job_dir(const std::string& id) const;
  bool persist(const wire::JobRecord& record);  // state.json, atomically (under mutex_)
  // insufficient_storage for a full disk (507), job_store_failed otherwise.
  static Error store_error(const Status& st);
  void notify();
  void worker_loop();
  void janitor_loop();
  void run_one(const std::string& id);
  void remove_job_files(const std::string& id);

  ServiceOptions options_;
  ServiceMetrics metrics_;
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::condition_variable queue_cv_;
  std::map<std::string, std::shared_ptr<Job>> jobs_;
  std::map<std::pair<std::string, std::string>, std::string> idempotency_;  // (owner, key) -> id
  std::deque<std::string> queue_;
  std::set<std::string> unpersisted_;  // jobs whose last state.json write failed (retried)
  std::size_t reserved_ = 0;
  int busy_ = 0;
  int validations_ = 0;
  std::condition_variable validation_cv_;
  std::uint64_t version_ = 0;
  std::map<std::string, std::pair<double, std::uint64_t>> stage_seconds_;
  double run_seconds_sum_ = 0;
  double pipeline_seconds_sum_ = 0;
  std::uint64_t runs_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace pdemesh::server
