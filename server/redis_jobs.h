// The job service of a cluster (--redis): job records, the queue and the events live in Redis,
// the blobs (uploads, attempt folders, results) in DATA, a folder every node mounts. Any API node
// serves any job; any worker runs any job. Keys (all under "pdemesh:"):
//   job:<id>            hash: ver (compare-and-set counter), status, attempt, record (state.json's
//                       JSON), owner, entry (its queue entry), published (the attempt whose result
//                       is the job's, set once)
//   idem:<owner>:<key>  the job an Idempotency-Key created (owner-scoped)
//   queue               stream + consumer group "workers": one entry per job until it ends
//   events              stream of every state change {job, status, attempt, levels}: wakes event
//                       streams on every API node and tells a worker its job was canceled
//   finished            sorted set: finished jobs by their end (each API node expires by its TTL)
//   counts, stats       hashes: jobs by status; run time sums for /metrics and Retry-After
// Every write is a Lua script that checks `ver` first, so two nodes never both win a transition:
// a worker whose lease expired and whose job was reclaimed finds its next write refused and stops;
// a late duplicate can never publish over a result (docs/decisions/scale_out.md).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "server/job_files.h"
#include "server/job_service.h"
#include "server/redis_client.h"

namespace pdemesh::server {

struct ClusterOptions {
  RedisEndpoint redis;
  bool serve_api = true;             // role api or all: uploads, queries, expiry
  bool run_jobs = true;              // role worker or all: takes jobs from the queue
  double lease_seconds = 15;         // a running job not renewed this long is reclaimed
  double redis_timeout_seconds = 2;  // connect and command timeout
};

class RedisJobService : public JobService {
 public:
  RedisJobService(ServiceOptions options, ClusterOptions cluster);
  ~RedisJobService() override;
  RedisJobService(const RedisJobService&) = delete;
  RedisJobService& operator=(const RedisJobService&) = delete;

  Status open();  // the blob folder and the consumer group (a Redis still starting is not an error)
  void start();   // event reader, worker and janitor threads as the role asks
  void stop();    // running jobs are handed back to the queue; threads joined

  bool try_reserve() override;
  void release_reservation() override;
  std::string staging_dir(const std::string& id) const override;
  Result<UploadInfo> validate_upload(const std::string& input_path, const std::string& test_hook) override;
  Status commit(wire::JobRecord record) override;
  void discard_staging(const std::string& id) override;

  std::optional<wire::JobRecord> get(const std::string& id, const std::string& owner) const override;
  std::optional<std::string> find_idempotent(const std::string& owner, const std::string& key) const override;
  std::optional<std::string> level_path(const wire::JobRecord& job, int level) const override;
  std::optional<std::string> texture_path(const wire::JobRecord& job, const std::string& file) const override;
  std::optional<std::string> stream_path(const wire::JobRecord& job) const override;
  std::optional<std::string> input_path(const wire::JobRecord& job) const override;
  std::string stored_manifest(const wire::JobRecord& job) const override;
  std::optional<std::string> stored_report(const wire::JobRecord& job) const override;
  std::int64_t expires_at_ms(const wire::JobRecord& job) const override;

  DeleteOutcome cancel_or_delete(const std::string& id, const std::string& owner,
                                 wire::JobRecord* after) override;

  std::uint64_t wait_change(std::uint64_t version, double timeout_seconds) const override;
  std::uint64_t version() const override;

  Snapshot snapshot() const override;
  bool accepting() const override;
  bool stopping() const override;
  int retry_after_seconds() const override;
  std::optional<Error> unavailable() const override;

  ServiceMetrics& metrics() override { return metrics_; }
  const ServiceOptions& options() const override { return options_; }

 private:
  struct Stored {  // a job as read from Redis
    std::uint64_t ver = 0;
    wire::JobRecord record;
    std::string published;
  };
  struct Running {  // a job this node's worker runs now
    std::string attempt;
    std::atomic<bool> lost{false};  // canceled, reclaimed by another worker or deleted
  };
  struct Put {             // one compare-and-set write of a record
    bool ack = false;      // the job ends: its queue entry is acknowledged and deleted
    bool publish = false;  // the attempt's result becomes the job's (refused if one already is)
  };

  std::string job_dir(const std::string& id) const;
  JobFolders folders(const wire::JobRecord& job) const;  // where its files are (job_files.h)
  std::string attempt_dir(const wire::JobRecord& job) const;
  std::string result_dir(const wire::JobRecord& job) const;  // of the published attempt
  Result<std::optional<Stored>> read(RedisClient& redis, const std::string& id) const;
  // The new version, 0 when `ver` is no longer current (someone else wrote), -1 when the job is gone.
  Result<long long> put(RedisClient& redis, std::uint64_t ver, const wire::JobRecord& r, Put how) const;
  Result<long long> remove(RedisClient& redis, const Stored& job) const;
  void remove_job_files(const std::string& id) const;
  void mark(bool reachable) const;
  void bump();

  void event_loop();
  void worker_loop(int index);
  void janitor_loop();
  void run_entry(RedisClient& redis, const std::string& consumer, const std::string& entry,
                 const std::string& id);

  ServiceOptions options_;
  ClusterOptions cluster_;
  ServiceMetrics metrics_;
  mutable RedisPool pool_;
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::condition_variable validation_cv_;
  std::uint64_t version_ = 0;
  std::size_t reserved_ = 0;
  int validations_ = 0;
  int busy_ = 0;
  bool stopping_ = false;
  mutable std::atomic<bool> reachable_{false};
  std::map<std::string, std::shared_ptr<Running>> running_;                // job id -> the local run
  std::map<std::string, std::pair<double, std::uint64_t>> stage_seconds_;  // this node's runs
  std::vector<std::thread> threads_;
};

}  // namespace pdemesh::server
