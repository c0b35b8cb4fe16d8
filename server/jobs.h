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
#include "server/job_files.h"
#include "server/job_service.h"
#include "server/worker.h"

namespace pdemesh::server {

class JobManager : public JobService {
 public:
  explicit JobManager(ServiceOptions options);
  ~JobManager() override;
  JobManager(const JobManager&) = delete;
  JobManager& operator=(const JobManager&) = delete;

  Status open();  // creates/scans the store and recovers; call once before start()
  void start();   // worker and janitor threads
  void stop();    // stops accepting work, stops running children, joins threads

  // ---- uploads: reserve a queue slot, stream the body to a staging folder, validate, commit ----
  // A reservation counts against the queue bound from the moment it is made, so twenty concurrent
  // uploads cannot overshoot the queue.
  bool try_reserve() override;
  void release_reservation() override;
  // Staging folder for one upload (DATA/jobs/.tmp-<id>); removed at the next open() if abandoned.
  std::string staging_dir(const std::string& id) const override;
  Result<UploadInfo> validate_upload(const std::string& input_path, const std::string& test_hook) override;
  // Moves the staging folder into place and queues the job (consumes the reservation).
  Status commit(wire::JobRecord record) override;
  void discard_staging(const std::string& id) override;

  // ---- queries (owner must match; a mismatch looks exactly like a missing job) ----
  std::optional<wire::JobRecord> get(const std::string& id, const std::string& owner) const override;
  std::optional<std::string> find_idempotent(const std::string& owner, const std::string& key) const override;
  // Path of a level's GLB when it can be served now (succeeded: result/, running: partial/).
  std::optional<std::string> level_path(const wire::JobRecord& job, int level) const override;
  // Path of one of the job's texture files when it can be served now (a name the job lists, from
  // result/ or, while it runs, partial/); nullopt for any other name.
  std::optional<std::string> texture_path(const wire::JobRecord& job, const std::string& file) const override;
  std::optional<std::string> stream_path(const wire::JobRecord& job) const override;
  // Path of the upload as stored (kept until the job is deleted or expires).
  std::optional<std::string> input_path(const wire::JobRecord& job) const override;
  std::string stored_manifest(const wire::JobRecord& job) const override;
  std::optional<std::string> stored_report(const wire::JobRecord& job) const override;
  std::int64_t expires_at_ms(const wire::JobRecord& job) const override;

  // DELETE: cancels a queued/running job (returns it), or deletes a finished one (nullopt).
  DeleteOutcome cancel_or_delete(const std::string& id, const std::string& owner,
                                 wire::JobRecord* after) override;

  // Blocks until the job changed after `version` or timeout; returns the current version.
  std::uint64_t wait_change(std::uint64_t version, double timeout_seconds) const override;
  std::uint64_t version() const override;

  // ---- state for /readyz and /metrics ----
  Snapshot snapshot() const override;
  bool accepting() const override;
  bool stopping() const override;  // stop() was called: long-lived responses (SSE) should end
  int retry_after_seconds() const override;

  ServiceMetrics& metrics() override { return metrics_; }
  const ServiceOptions& options() const override { return options_; }

 private:
  struct Job {
    wire::JobRecord record;
    bool cancel_requested = false;
  };

  std::string job_dir(const std::string& id) const;
  JobFolders folders(const wire::JobRecord& job) const;  // where its files are (job_files.h)
  bool persist(const wire::JobRecord& record);           // state.json, atomically (under mutex_)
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
