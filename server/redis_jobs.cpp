#include "server/redis_jobs.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/level_encoder.h"
#include "core/stream.h"
#include "server/job_files.h"
#include "server/job_run.h"
#include "server/util.h"

namespace pdemesh::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using wire::JobRecord;
using wire::JobStatus;

const std::string kJob = "pdemesh:job:";
const std::string kIdem = "pdemesh:idem:";
const std::string kQueue = "pdemesh:queue";
const std::string kEvents = "pdemesh:events";
// Finished jobs by their end time; each API node deletes those older than its own --result-ttl (the
// expiry is the API side's policy, as the expires_at it shows: workers need not know it).
const std::string kFinished = "pdemesh:finished";
const std::string kCounts = "pdemesh:counts";
const std::string kStats = "pdemesh:stats";
const std::string kGroup = "workers";
// The events stream is a wake-up channel, not the record: it is trimmed (approximately, which is
// cheap) to this many entries; a node that was away longer than that re-reads the records anyway.
const std::string kEventsKept = "100000";
// Stage and progress are written at most this often (levels and textures at once): each write is
// a round trip and an event every node reads, and a viewer's progress bar needs no more.
constexpr double kProgressWriteSeconds = 0.5;
// After a read that returned events the reader waits this long before the next, so that a busy
// cluster's events arrive in batches (a bounded number of reads per second per node, whatever the
// job rate) at the cost of this much latency for event streams and for cancel.
constexpr double kEventBatchSeconds = 0.05;
// An upload staging folder older than this belongs to a node that died mid-upload.
constexpr double kStaleStagingSeconds = 3600;

// KEYS: job, idem, queue, events, counts. ARGV: id, record, owner, has_idem.
// The job, its queue entry and its idempotency key appear together or not at all. Repeating the
// call (a reply lost with the connection) changes nothing and answers the same id.
const RedisScript kCommit(R"lua(
if ARGV[4] == '1' then
  local existing = redis.call('GET', KEYS[2])
  if existing then return {0, existing} end
end
if redis.call('EXISTS', KEYS[1]) == 1 then return {2, ARGV[1]} end
local entry = redis.call('XADD', KEYS[3], '*', 'job', ARGV[1])
redis.call('HSET', KEYS[1], 'ver', 1, 'status', 'queued', 'attempt', 0, 'record', ARGV[2],
           'owner', ARGV[3], 'entry', entry)
if ARGV[4] == '1' then redis.call('SET', KEYS[2], ARGV[1]) end
redis.call('HINCRBY', KEYS[5], 'queued', 1)
redis.call('XADD', KEYS[4], 'MAXLEN', '~', ARGV[5], '*', 'job', ARGV[1], 'status', 'queued', 'attempt', '0',
           'levels', '0')
return {1, ARGV[1]}
)lua");

// KEYS: job, queue, events, counts, finished. ARGV: ver, record, status, attempt, ack, group, id,
// publish, finished_at_ms (0 = not finished), levels, events kept.
// Compare-and-set on `ver`: -1 the job is gone, 0 someone else wrote first, else the new version.
const RedisScript kPut(R"lua(
local cur = redis.call('HMGET', KEYS[1], 'ver', 'status', 'published', 'entry')
if not cur[1] then return -1 end
if cur[1] ~= ARGV[1] then return 0 end
if ARGV[8] == '1' and cur[3] then return 0 end
local nv = tonumber(cur[1]) + 1
redis.call('HSET', KEYS[1], 'ver', nv, 'status', ARGV[3], 'attempt', ARGV[4], 'record', ARGV[2])
if ARGV[8] == '1' then redis.call('HSET', KEYS[1], 'published', ARGV[4]) end
if cur[2] ~= ARGV[3] then
  redis.call('HINCRBY', KEYS[4], cur[2], -1)
  redis.call('HINCRBY', KEYS[4], ARGV[3], 1)
end
if ARGV[5] == '1' and cur[4] then
  redis.call('XACK', KEYS[2], ARGV[6], cur[4])
  redis.call('XDEL', KEYS[2], cur[4])
end
if ARGV[9] ~= '0' then redis.call('ZADD', KEYS[5], ARGV[9], ARGV[7]) end
redis.call('XADD', KEYS[3], 'MAXLEN', '~', ARGV[11], '*', 'job', ARGV[7], 'status', ARGV[3],
           'attempt', ARGV[4], 'levels', ARGV[10])
return nv
)lua");

// KEYS: job, idem, finished, counts, events, queue. ARGV: id, ver, has_idem, events kept, group.
// Deletes a finished job unless it changed since it was read: 1 deleted, 0 gone, -1 changed.
const RedisScript kDelete(R"lua(
local cur = redis.call('HMGET', KEYS[1], 'ver', 'status', 'entry')
if not cur[1] then return 0 end
if cur[1] ~= ARGV[2] then return -1 end
if cur[2] ~= 'succeeded' and cur[2] ~= 'failed' and cur[2] ~= 'canceled' then return -1 end
redis.call('DEL', KEYS[1])
if ARGV[3] == '1' and redis.call('GET', KEYS[2]) == ARGV[1] then redis.call('DEL', KEYS[2]) end
redis.call('ZREM', KEYS[3], ARGV[1])
redis.call('HINCRBY', KEYS[4], cur[2], -1)
if cur[3] then
  redis.call('XACK', KEYS[6], ARGV[5], cur[3])
  redis.call('XDEL', KEYS[6], cur[3])
end
redis.call('XADD', KEYS[5], 'MAXLEN', '~', ARGV[4], '*', 'job', ARGV[1], 'status', 'deleted', 'attempt', '0',
           'levels', '0')
return 1
)lua");

// KEYS: queue, job. ARGV: group, entry, consumer, attempt.
// Renews a worker's lease: resets the idle time of its pending entry, but only while the entry is
// still its own and the job still runs as its attempt (1), else 0: the lease is lost.
const RedisScript kRenew(R"lua(
local a = redis.call('HMGET', KEYS[2], 'attempt', 'status')
if a[1] ~= ARGV[4] or a[2] ~= 'running' then return 0 end
local p = redis.call('XPENDING', KEYS[1], ARGV[1], ARGV[2], ARGV[2], 1)
if #p == 0 or p[1][2] ~= ARGV[3] then return 0 end
redis.call('XCLAIM', KEYS[1], ARGV[1], ARGV[3], 0, ARGV[2], 'JUSTID')
return 1
)lua");

std::string idem_key(const std::string& owner, const std::string& key) { return kIdem + owner + ":" + key; }

// A stream entry [id, [field, value, ...]] as (id, fields).
std::pair<std::string, std::map<std::string, std::string>> entry_of(const RedisValue& e) {
  std::pair<std::string, std::map<std::string, std::string>> out;
  if (e.type != RedisValue::Type::array || e.elements.size() < 2) return out;
  out.first = e.elements[0].str;
  const auto& f = e.elements[1].elements;
  for (std::size_t i = 0; i + 1 < f.size(); i += 2) out.second[f[i].str] = f[i + 1].str;
  return out;
}

double to_double(const std::string& s) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  return end && end != s.c_str() ? v : 0;
}

std::string node_name() {
  char host[256] = {0};
  ::gethostname(host, sizeof host - 1);
  return std::string(host) + ":" + std::to_string(::getpid());
}

void sleep_s(double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }

}  // namespace

RedisJobService::RedisJobService(ServiceOptions options, ClusterOptions cluster)
    : options_(std::move(options)),
      cluster_(std::move(cluster)),
      pool_(cluster_.redis, cluster_.redis_timeout_seconds, 16) {}

RedisJobService::~RedisJobService() { stop(); }

std::string RedisJobService::job_dir(const std::string& id) const {
  return (fs::path(options_.data_dir) / "jobs" / id).string();
}

JobFolders RedisJobService::folders(const JobRecord& job) const {
  return {job_dir(job.id), result_dir(job), fs::path(attempt_dir(job)) / "partial"};
}

std::string RedisJobService::staging_dir(const std::string& id) const {
  return server::staging_dir(options_.data_dir, id);
}

std::string RedisJobService::attempt_dir(const JobRecord& job) const {
  return (fs::path(job_dir(job.id)) / "attempts" / std::to_string(job.attempts)).string();
}

std::string RedisJobService::result_dir(const JobRecord& job) const {
  return (fs::path(attempt_dir(job)) / "result").string();
}

void RedisJobService::mark(bool reachable) const {
  const bool was = reachable_.exchange(reachable);
  if (was != reachable) {
    log_line("store",
             std::string("\"event\":") + (reachable ? "\"redis_reachable\"" : "\"redis_unreachable\""));
  }
}

void RedisJobService::bump() {
  std::lock_guard lock(mutex_);
  ++version_;
  changed_.notify_all();
}

Status RedisJobService::open() {
  const fs::path jobs = fs::path(options_.data_dir) / "jobs";
  std::error_code ec;
  fs::create_directories(jobs, ec);
  if (ec || !fs::is_directory(jobs, ec)) {
    return make_error(ErrorKind::invalid_option, "data_dir_unusable",
                      "the data folder cannot be created or is not a folder");
  }
  // Other nodes share this folder: only staging folders old enough to be abandoned are removed.
  const auto now = fs::file_time_type::clock::now();
  for (const auto& entry : fs::directory_iterator(jobs, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(".tmp-", 0) != 0 && name.rfind(".trash-", 0) != 0) continue;
    const auto t = fs::last_write_time(entry.path(), ec);
    if (!ec && std::chrono::duration<double>(now - t).count() > kStaleStagingSeconds)
      remove_tree(entry.path());
  }
  auto redis = pool_.take();
  auto r = redis->command({"XGROUP", "CREATE", kQueue, kGroup, "0", "MKSTREAM"});
  if (!r && r.error().message.find("BUSYGROUP") == std::string::npos) {
    // Not fatal: a cluster starts in any order; /readyz says not ready until Redis answers.
    log_line("store", "\"event\":\"redis_not_ready\",\"code\":" + json_string(r.error().code));
    mark(false);
  } else {
    mark(true);
    // A job that got 202 must survive a Redis restart: say so loudly when Redis does not keep an
    // append-only file (the deployment's redis.conf decides; docs/decisions/scale_out.md).
    auto aof = redis->command({"CONFIG", "GET", "appendonly"});
    auto fsync = redis->command({"CONFIG", "GET", "appendfsync"});
    if (aof && fsync && aof->elements.size() == 2 && fsync->elements.size() == 2 &&
        (aof->elements[1].str != "yes" || fsync->elements[1].str != "always")) {
      log_line("store",
               "\"event\":\"redis_not_durable\",\"appendonly\":" + json_string(aof->elements[1].str) +
                   ",\"appendfsync\":" + json_string(fsync->elements[1].str));
    }
  }
  log_line("store", "\"event\":\"opened\",\"mode\":\"redis\",\"api\":" +
                        std::string(cluster_.serve_api ? "true" : "false") +
                        ",\"worker\":" + std::string(cluster_.run_jobs ? "true" : "false"));
  return Status::success();
}

void RedisJobService::start() {
  threads_.emplace_back([this] { event_loop(); });
  if (cluster_.run_jobs) {
    for (int i = 0; i < std::max(1, options_.workers); ++i)
      threads_.emplace_back([this, i] { worker_loop(i); });
  }
  if (cluster_.serve_api) threads_.emplace_back([this] { janitor_loop(); });
}

void RedisJobService::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
    ++version_;
    changed_.notify_all();
  }
  validation_cv_.notify_all();
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
  log_line("store", "\"event\":\"stopped\",\"redis_round_trips\":" + std::to_string(redis_round_trips()));
}

bool RedisJobService::stopping() const {
  std::lock_guard lock(mutex_);
  return stopping_;
}

std::optional<Error> RedisJobService::unavailable() const {
  if (reachable_.load()) return std::nullopt;
  return make_error(ErrorKind::internal, kStoreUnavailable,
                    "the job store (Redis) is unreachable; nothing was accepted, retry later");
}

// ---- Redis reads and writes -------------------------------------------------------------------

Result<std::optional<RedisJobService::Stored>> RedisJobService::read(RedisClient& redis,
                                                                     const std::string& id) const {
  auto r = redis.command({"HMGET", kJob + id, "ver", "record", "published"});
  if (!r) {
    if (is_unavailable(r.error())) mark(false);
    return r.error();
  }
  mark(true);
  if (r->elements.size() != 3 || r->elements[0].is_nil() || r->elements[1].is_nil()) {
    return std::optional<Stored>();
  }
  auto rec = wire::job_from_store_json(r->elements[1].str);
  if (!rec.ok() || rec->id != id) return std::optional<Stored>();
  Stored s;
  s.ver = static_cast<std::uint64_t>(std::stoull(r->elements[0].str));
  s.record = std::move(*rec);
  s.published = r->elements[2].str;
  return std::optional<Stored>(std::move(s));
}

Result<long long> RedisJobService::put(RedisClient& redis, std::uint64_t ver, const JobRecord& r,
                                       Put how) const {
  const std::int64_t finished = wire::is_terminal(r.status) ? r.finished_at_ms : 0;
  auto v = redis.eval(kPut, {kJob + r.id, kQueue, kEvents, kCounts, kFinished},
                      {std::to_string(ver), wire::job_store_json(r), wire::to_string(r.status),
                       std::to_string(r.attempts), how.ack ? "1" : "0", kGroup, r.id, how.publish ? "1" : "0",
                       std::to_string(finished), std::to_string(r.levels.size()), kEventsKept});
  if (!v) {
    if (is_unavailable(v.error())) mark(false);
    return v.error();
  }
  mark(true);
  return v->integer;
}

Result<long long> RedisJobService::remove(RedisClient& redis, const Stored& job) const {
  const JobRecord& r = job.record;
  const bool idem = !r.idempotency_key.empty();
  auto v = redis.eval(kDelete,
                      {kJob + r.id, idem ? idem_key(r.owner, r.idempotency_key) : kIdem + "-", kFinished,
                       kCounts, kEvents, kQueue},
                      {r.id, std::to_string(job.ver), idem ? "1" : "0", kEventsKept, kGroup});
  if (!v) return v.error();
  return v->integer;
}

void RedisJobService::remove_job_files(const std::string& id) const {
  const fs::path dir = job_dir(id);
  const fs::path trash = fs::path(options_.data_dir) / "jobs" / (".trash-" + id);
  std::error_code ec;
  fs::rename(dir, trash, ec);
  remove_tree(ec ? dir : trash);
}

// ---- uploads ----------------------------------------------------------------------------------

bool RedisJobService::try_reserve() {
  auto redis = pool_.take();
  auto q = redis->command({"HGET", kCounts, "queued"});
  if (!q) {
    if (is_unavailable(q.error())) mark(false);
    return false;
  }
  mark(true);
  const long long queued = q->is_nil() ? 0 : std::max(0LL, std::stoll(q->str));
  std::lock_guard lock(mutex_);
  // The bound is the cluster's queue (Redis) plus this node's uploads in flight; other nodes'
  // uploads in flight may overshoot it by their count, which a queue of this kind tolerates.
  if (stopping_ ||
      static_cast<std::size_t>(queued) + reserved_ >= static_cast<std::size_t>(options_.queue_size))
    return false;
  ++reserved_;
  return true;
}

void RedisJobService::release_reservation() {
  std::lock_guard lock(mutex_);
  if (reserved_ > 0) --reserved_;
}

void RedisJobService::discard_staging(const std::string& id) { remove_tree(staging_dir(id)); }

Result<UploadInfo> RedisJobService::validate_upload(const std::string& input_path,
                                                    const std::string& test_hook) {
  {
    std::unique_lock lock(mutex_);
    validation_cv_.wait(lock,
                        [&] { return stopping_ || validations_ < std::max(1, options_.max_validations); });
    ++validations_;
  }
  struct Release {
    RedisJobService* self;
    ~Release() {
      {
        std::lock_guard lock(self->mutex_);
        --self->validations_;
      }
      self->validation_cv_.notify_one();
    }
  } release{this};
  return check_upload_in_child(options_, input_path, test_hook, metrics_, [this] { return stopping(); });
}

Status RedisJobService::commit(JobRecord record) {
  const fs::path staging = staging_dir(record.id);
  json spec = {{"options", json::parse(record.options.to_json())},
               {"threads", options_.job_threads},
               {"test_hook", record.test_hook}};
  auto fail = [&](Error e, bool remove_files) {
    if (remove_files) remove_tree(job_dir(record.id));
    discard_staging(record.id);
    release_reservation();
    return Status(std::move(e));
  };
  if (Status written = write_file_atomic((staging / "job.json").string(), spec.dump(2)); !written) {
    return fail(job_store_error(written), false);
  }
  // The blobs are in place before the job exists in Redis: a worker that takes it at once finds them.
  std::error_code ec;
  fs::rename(staging, job_dir(record.id), ec);
  if (ec) return fail(job_store_error(Status::success()), false);
  sync_directory((fs::path(options_.data_dir) / "jobs").string());

  auto redis = pool_.take();
  const bool idem = !record.idempotency_key.empty();
  const std::string key = idem ? idem_key(record.owner, record.idempotency_key) : kIdem + "-";
  auto v = redis->eval(kCommit, {kJob + record.id, key, kQueue, kEvents, kCounts},
                       {record.id, wire::job_store_json(record), record.owner, idem ? "1" : "0", kEventsKept},
                       /*retry=*/true);
  if (!v) {
    if (!is_unavailable(v.error())) return fail(v.error(), true);
    mark(false);
    // The reply may have been lost after Redis applied the script: ask once more before saying no.
    auto exists = redis->command({"EXISTS", kJob + record.id});
    if (!exists) {
      // Outcome unknown: the files stay (a job without them would fail); nothing is acknowledged.
      log_job(record, "commit_outcome_unknown");
      return fail(*unavailable(), false);
    }
    if (exists->integer == 0) return fail(*unavailable(), true);
  } else if (v->elements.size() == 2 && v->elements[0].integer == 0 && v->elements[1].str != record.id) {
    return fail(make_error(ErrorKind::invalid_option, "idempotency_key_in_use",
                           "another request with this Idempotency-Key created a job first"),
                true);
  }
  mark(true);
  release_reservation();
  ++metrics_.jobs_created;
  log_job(record, "queued", "\"input_bytes\":" + std::to_string(record.input_bytes));
  return Status::success();
}

// ---- queries ----------------------------------------------------------------------------------

std::optional<JobRecord> RedisJobService::get(const std::string& id, const std::string& owner) const {
  auto redis = pool_.take();
  auto s = read(*redis, id);
  if (!s || !*s || (*s)->record.owner != owner) return std::nullopt;
  return std::move((*s)->record);
}

std::optional<std::string> RedisJobService::find_idempotent(const std::string& owner,
                                                            const std::string& key) const {
  auto redis = pool_.take();
  auto r = redis->command({"GET", idem_key(owner, key)});
  if (!r || r->is_nil()) return std::nullopt;
  return r->str;
}

std::optional<std::string> RedisJobService::level_path(const JobRecord& job, int level) const {
  return served_level_path(job, folders(job), level);
}

std::optional<std::string> RedisJobService::texture_path(const JobRecord& job,
                                                         const std::string& file) const {
  return served_texture_path(job, folders(job), file);
}

std::optional<std::string> RedisJobService::stream_path(const JobRecord& job) const {
  return served_stream_path(job, folders(job));
}

std::optional<std::string> RedisJobService::input_path(const JobRecord& job) const {
  return stored_input_path(folders(job));
}

std::string RedisJobService::stored_manifest(const JobRecord& job) const {
  return server::stored_manifest(job, folders(job));
}

std::optional<std::string> RedisJobService::stored_report(const JobRecord& job) const {
  return server::stored_report(job, folders(job));
}

std::int64_t RedisJobService::expires_at_ms(const JobRecord& job) const {
  return result_expiry_ms(job, options_.result_ttl_seconds);
}

RedisJobService::DeleteOutcome RedisJobService::cancel_or_delete(const std::string& id,
                                                                 const std::string& owner, JobRecord* after) {
  auto redis = pool_.take();
  // Compare-and-set: a worker's progress write between the read and the write makes us read again.
  for (int round = 0; round < 20; ++round) {
    auto s = read(*redis, id);
    if (!s || !*s || (*s)->record.owner != owner) return DeleteOutcome::not_found;
    Stored& job = **s;
    JobRecord& r = job.record;
    if (r.status == JobStatus::queued || r.status == JobStatus::running) {
      const bool running = r.status == JobStatus::running;
      r.status = JobStatus::canceled;
      r.error = make_error(ErrorKind::canceled, "job_canceled",
                           running ? "the job was canceled by its owner while it was running"
                                   : "the job was canceled by its owner before it started");
      r.finished_at_ms = now_ms();
      auto v = put(*redis, job.ver, r, {.ack = true, .publish = false});
      if (!v) return DeleteOutcome::not_found;
      if (*v < 0) return DeleteOutcome::not_found;
      if (*v == 0) continue;
      log_job(r, "canceled");
      if (after) *after = r;
      return DeleteOutcome::canceled;
    }
    auto v = remove(*redis, job);
    if (!v || *v == 0) return DeleteOutcome::not_found;
    if (*v < 0) continue;
    log_job(r, "deleted");
    remove_job_files(id);
    return DeleteOutcome::deleted;
  }
  return DeleteOutcome::not_found;
}

std::uint64_t RedisJobService::version() const {
  std::lock_guard lock(mutex_);
  return version_;
}

std::uint64_t RedisJobService::wait_change(std::uint64_t version, double timeout_seconds) const {
  std::unique_lock lock(mutex_);
  changed_.wait_for(lock, std::chrono::duration<double>(timeout_seconds),
                    [&] { return version_ != version || stopping_; });
  return version_;
}

RedisJobService::Snapshot RedisJobService::snapshot() const {
  Snapshot s;
  for (JobStatus st : {JobStatus::queued, JobStatus::running, JobStatus::succeeded, JobStatus::failed,
                       JobStatus::canceled}) {
    s.jobs_by_status[wire::to_string(st)] = 0;
  }
  auto redis = pool_.take();
  auto r = redis->pipeline({{"HGETALL", kCounts}, {"HGETALL", kStats}});
  if (r) {
    const auto& counts = (*r)[0].elements;
    for (std::size_t i = 0; i + 1 < counts.size(); i += 2) {
      if (s.jobs_by_status.count(counts[i].str))
        s.jobs_by_status[counts[i].str] =
            static_cast<std::uint64_t>(std::max(0.0, to_double(counts[i + 1].str)));
    }
    const auto& stats = (*r)[1].elements;
    for (std::size_t i = 0; i + 1 < stats.size(); i += 2) {
      const std::string& k = stats[i].str;
      const double v = to_double(stats[i + 1].str);
      if (k == "runs") s.runs = static_cast<std::uint64_t>(v);
      if (k == "run_seconds") s.run_seconds_sum = v;
      if (k == "pipeline_seconds") s.pipeline_seconds_sum = v;
    }
  }
  s.queue_depth = s.jobs_by_status["queued"];
  std::lock_guard lock(mutex_);
  s.reserved = reserved_;
  s.busy_workers = busy_;
  s.stage_seconds = stage_seconds_;
  return s;
}

bool RedisJobService::accepting() const {
  if (stopping() || !cluster_.serve_api) return false;
  auto redis = pool_.take();
  auto q = redis->command({"HGET", kCounts, "queued"});
  if (!q) {
    if (is_unavailable(q.error())) mark(false);
    return false;
  }
  mark(true);
  const long long queued = q->is_nil() ? 0 : std::max(0LL, std::stoll(q->str));
  std::lock_guard lock(mutex_);
  return static_cast<std::size_t>(queued) + reserved_ < static_cast<std::size_t>(options_.queue_size);
}

int RedisJobService::retry_after_seconds() const {
  if (!reachable_.load()) return 2;  // Redis restarts take seconds, not a queue's worth of jobs
  auto redis = pool_.take();
  auto r = redis->pipeline({{"HMGET", kStats, "runs", "run_seconds"}, {"HGET", kCounts, "queued"}});
  if (!r || (*r)[0].elements.size() != 2) return 5;
  const double runs = to_double((*r)[0].elements[0].str);
  if (runs <= 0) return 5;
  const double avg = to_double((*r)[0].elements[1].str) / runs;
  const double queued = to_double((*r)[1].str);
  const double est = avg * (queued + 1) / std::max(1, options_.workers);
  return static_cast<int>(std::clamp(est, 1.0, 300.0));
}

// ---- background loops -------------------------------------------------------------------------

void RedisJobService::event_loop() {
  auto redis = pool_.make();
  std::string last = "$";
  while (!stopping()) {
    if (last == "$") {
      // Start (or restart after an outage) from the newest entry: what happened before is in the
      // records, which every reader re-reads on the wake-up this loop gives.
      auto top = redis->command({"XREVRANGE", kEvents, "+", "-", "COUNT", "1"});
      if (!top) {
        mark(false);
        sleep_s(0.2);
        continue;
      }
      last = top->elements.empty() ? "0-0" : entry_of(top->elements[0]).first;
      bump();
    }
    auto r = redis->command({"XREAD", "COUNT", "1000", "BLOCK", "500", "STREAMS", kEvents, last});
    if (!r) {
      mark(false);
      last = "$";
      sleep_s(0.2);
      continue;
    }
    mark(true);
    if (r->is_nil() || r->elements.empty()) continue;
    bool any = false;
    for (const auto& stream : r->elements) {
      if (stream.elements.size() < 2) continue;
      for (const auto& e : stream.elements[1].elements) {
        auto [id, f] = entry_of(e);
        if (id.empty()) continue;
        last = id;
        any = true;
        std::lock_guard lock(mutex_);
        auto it = running_.find(f["job"]);
        // Cancel reaches the worker here, within one round trip of the write: another status, or
        // the same status from another attempt (the job was reclaimed), means the run is not ours.
        if (it != running_.end() && (f["status"] != "running" || f["attempt"] != it->second->attempt)) {
          it->second->lost = true;
        }
      }
    }
    if (any) {
      bump();
      sleep_s(kEventBatchSeconds);
    }
  }
}

void RedisJobService::janitor_loop() {
  auto redis = pool_.make();
  const double interval = std::clamp(static_cast<double>(options_.result_ttl_seconds) / 2, 0.2, 30.0);
  while (true) {
    {
      std::unique_lock lock(mutex_);
      changed_.wait_for(lock, std::chrono::duration<double>(interval), [&] { return stopping_; });
      if (stopping_) return;
    }
    auto due =
        redis->command({"ZRANGEBYSCORE", kFinished, "-inf",
                        std::to_string(now_ms() - options_.result_ttl_seconds * 1000), "LIMIT", "0", "100"});
    if (!due) continue;
    for (const auto& v : due->elements) {
      const std::string id = v.str;
      auto s = read(*redis, id);
      if (!s) break;
      if (!*s) {
        redis->command({"ZREM", kFinished, id});
        continue;
      }
      const std::int64_t exp = expires_at_ms((*s)->record);
      if (exp == 0 || exp > now_ms()) continue;
      // Several API nodes sweep; the script lets exactly one of them delete, and that one removes
      // the files.
      auto d = remove(*redis, **s);
      if (d && *d == 1) {
        log_job((*s)->record, "expired");
        remove_job_files(id);
      }
    }
  }
}

void RedisJobService::worker_loop(int index) {
  auto redis = pool_.make();
  const std::string consumer = node_name() + ":" + std::to_string(index);
  const std::string lease_ms = std::to_string(static_cast<long long>(cluster_.lease_seconds * 1000));
  while (!stopping()) {
    // First a job whose worker vanished (its lease ran out), then a new one.
    std::string entry, id;
    auto claimed = redis->command({"XAUTOCLAIM", kQueue, kGroup, consumer, lease_ms, "0-0", "COUNT", "1"});
    if (!claimed) {
      if (claimed.error().message.find("NOGROUP") != std::string::npos) {
        redis->command({"XGROUP", "CREATE", kQueue, kGroup, "0", "MKSTREAM"});
      } else {
        sleep_s(0.2);
      }
      continue;
    }
    if (claimed->elements.size() >= 2 && !claimed->elements[1].elements.empty()) {
      auto [e, f] = entry_of(claimed->elements[1].elements[0]);
      entry = e;
      id = f["job"];
      if (!entry.empty()) log_line("queue", "\"event\":\"reclaimed\",\"job\":" + json_string(id));
    }
    if (entry.empty()) {
      auto r = redis->command(
          {"XREADGROUP", "GROUP", kGroup, consumer, "COUNT", "1", "BLOCK", "1000", "STREAMS", kQueue, ">"},
          false);
      if (!r) {
        sleep_s(0.2);
        continue;
      }
      if (r->is_nil() || r->elements.empty() || r->elements[0].elements.size() < 2 ||
          r->elements[0].elements[1].elements.empty())
        continue;
      auto [e, f] = entry_of(r->elements[0].elements[1].elements[0]);
      entry = e;
      id = f["job"];
    }
    if (entry.empty()) continue;
    if (!is_job_id(id)) {
      redis->pipeline({{"XACK", kQueue, kGroup, entry}, {"XDEL", kQueue, entry}});
      continue;
    }
    run_entry(*redis, consumer, entry, id);
  }
}

void RedisJobService::run_entry(RedisClient& redis, const std::string& consumer, const std::string& entry,
                                const std::string& id) {
  // ---- take the job: queued (or running, when reclaimed) -> running as a new attempt ----
  Stored job;
  for (int round = 0;; ++round) {
    auto s = read(redis, id);
    if (!s) return;  // Redis away: the entry stays pending and is reclaimed after the lease
    if (!*s) {       // deleted
      redis.pipeline({{"XACK", kQueue, kGroup, entry}, {"XDEL", kQueue, entry}});
      return;
    }
    job = std::move(**s);
    JobRecord& r = job.record;
    if (wire::is_terminal(r.status)) {  // canceled while queued, or a finished job's stray entry
      redis.pipeline({{"XACK", kQueue, kGroup, entry}, {"XDEL", kQueue, entry}});
      return;
    }
    if (r.attempts >= options_.max_attempts) {
      // The delivery cap: every delivery starts an attempt (counted before the run, so a job that
      // kills its worker cannot loop), and the last one ended without a result.
      r.status = JobStatus::failed;
      r.error = make_error(ErrorKind::internal, "job_interrupted",
                           "the worker running this job stopped or vanished " + std::to_string(r.attempts) +
                               " time(s); it was not retried again");
      r.finished_at_ms = now_ms();
      auto v = put(redis, job.ver, r, {.ack = true, .publish = false});
      if (v && *v == 0 && round < 5) continue;
      log_job(r, "failed_after_attempts");
      return;
    }
    r.status = JobStatus::running;
    ++r.attempts;
    r.started_at_ms = now_ms();
    r.stage.clear();
    r.progress = 0;
    r.levels.clear();
    r.textures.clear();
    r.error.reset();
    auto v = put(redis, job.ver, r, {});
    if (!v || *v < 0) return;
    if (*v == 0) {
      if (round < 5) continue;
      return;
    }
    job.ver = static_cast<std::uint64_t>(*v);
    break;
  }
  JobRecord& r = job.record;
  log_job(r, "started", "\"consumer\":" + json_string(consumer));
  auto run = std::make_shared<Running>();
  run->attempt = std::to_string(r.attempts);
  {
    std::lock_guard lock(mutex_);
    running_[id] = run;
    ++busy_;
  }
  const fs::path dir = job_dir(id);
  const fs::path out = attempt_dir(r);
  remove_tree(out);
  std::error_code ec;
  fs::create_directories(out, ec);

  // A write of the running record; false when the run is no longer ours. A lost reply is told
  // apart from a lost job by reading back: only this attempt writes a running record of itself.
  auto write = [&](const Put& how) -> bool {
    for (int round = 0; round < 5; ++round) {
      auto v = put(redis, job.ver, r, how);
      if (!v) return is_unavailable(v.error());  // Redis away: keep running, the next write retries
      if (*v > 0) {
        job.ver = static_cast<std::uint64_t>(*v);
        return true;
      }
      if (*v < 0) return false;
      auto s = read(redis, id);
      if (!s) return true;
      if (!*s) return false;
      const JobRecord& now = (*s)->record;
      if (now.status != JobStatus::running || now.attempts != r.attempts) return false;
      job.ver = (*s)->ver;
    }
    return false;
  };

  std::optional<Error> child_error;
  bool done = false;
  double pipeline_seconds = 0;
  std::string stage;
  double stage_t0 = monotonic_seconds();
  double last_progress_write = 0;
  double last_renew = monotonic_seconds();
  const double renew_every = std::max(0.2, cluster_.lease_seconds / 3);
  auto account_stage = [&](double now) {
    if (stage.empty()) return;
    std::lock_guard lock(mutex_);
    auto& acc = stage_seconds_[stage];
    acc.first += now - stage_t0;
    ++acc.second;
  };
  const ChildOutcome outcome = run_child(
      run_job_args(options_, dir.string(), out.string()), run_job_limits(options_),
      [&](const std::string& line) {
        json j = json::parse(line, nullptr, false);
        if (!j.is_object() || run->lost) return;
        const std::string ev = j.value("event", "");
        if (ev == "error" && j.contains("error")) {
          child_error = wire::error_from_json(j["error"].dump());
          return;
        }
        if (ev == "done") {
          done = true;
          pipeline_seconds = j.value("pipeline_seconds", 0.0);
          return;
        }
        bool now_write = false;
        const double now = monotonic_seconds();
        if (ev == "progress") {
          const std::string st = j.value("stage", "");
          r.progress = std::clamp(j.value("percent", 0.0), 0.0, 100.0);
          if (st != stage) {
            account_stage(now);
            stage = st;
            stage_t0 = now;
            r.stage = st;
          }
          now_write = now - last_progress_write >= kProgressWriteSeconds;
        } else if (ev == "textures" && j.contains("textures") && r.levels.empty()) {
          r.textures = wire::textures_from_json(j["textures"].dump());
          now_write = true;
        } else if (ev == "level") {
          r.levels.push_back({j.value("level", 0), j.value("vertices", std::uint64_t{0}),
                              j.value("faces", std::uint64_t{0}), j.value("bytes", std::uint64_t{0})});
          now_write = true;
        }
        if (now_write) {
          last_progress_write = now;
          if (!write({})) run->lost = true;
        }
      },
      [&] {
        if (run->lost || stopping()) return true;
        const double now = monotonic_seconds();
        if (now - last_renew >= renew_every) {
          last_renew = now;
          auto v = redis.eval(kRenew, {kQueue, kJob + id}, {kGroup, entry, consumer, run->attempt}, true);
          if (v && v->integer == 0) {
            log_job(r, "lease_lost");
            run->lost = true;
          }
        }
        return run->lost.load();
      });
  account_stage(monotonic_seconds());
  {
    std::lock_guard lock(mutex_);
    running_.erase(id);
    --busy_;
  }
  r.run_seconds = outcome.seconds;
  r.pipeline_seconds = pipeline_seconds;
  const bool success = outcome.end == ChildOutcome::End::exited && outcome.exit_code == 0 && done;
  if (run->lost) {
    // Canceled, deleted or reclaimed: someone else wrote the record; this attempt leaves no trace.
    remove_tree(out);
    log_job(r, "attempt_abandoned");
    return;
  }
  if (stopping() && !success) {
    // An orderly stop: the job goes back to the queue at once (its entry made claimable now rather
    // than after the lease) and the interrupted run does not count as an attempt.
    remove_tree(out);
    r.status = JobStatus::queued;
    --r.attempts;
    r.stage.clear();
    r.progress = 0;
    r.levels.clear();
    r.textures.clear();
    if (write({})) {
      redis.command({"XCLAIM", kQueue, kGroup, consumer, "0", entry, "IDLE",
                     std::to_string(static_cast<long long>(cluster_.lease_seconds * 1000) + 1000), "JUSTID"});
    }
    log_job(r, "requeued_on_shutdown");
    return;
  }
  Put how{.ack = true, .publish = false};
  if (success) {
    fs::rename(out / "result.tmp", out / "result", ec);
    if (!ec) {
      sync_directory(out.string());
      r.textures = result_textures(out / "result");
      r.status = JobStatus::succeeded;
      r.progress = 100;
      r.stage = "done";
      how.publish = true;
    } else {
      r.status = JobStatus::failed;
      r.error = make_error(ErrorKind::internal, "result_store_failed",
                           "the job's result could not be moved into the store");
    }
  } else {
    r.status = JobStatus::failed;
    r.error = run_failure(outcome, child_error, options_, metrics_);
    remove_tree(out / "result.tmp");
  }
  r.finished_at_ms = now_ms();
  // The end is written until Redis takes it or says the run is not ours: a result that exists but
  // is not published would be lost work, and a lease that runs out meanwhile only repeats it.
  bool ours = true;
  for (;;) {
    auto v = put(redis, job.ver, r, how);
    if (v && *v > 0) break;
    if (v && *v < 0) {
      ours = false;
      break;
    }
    if (v) {  // refused: published by another attempt, or our own write whose reply was lost
      auto s = read(redis, id);
      if (s && *s && (*s)->published == std::to_string(r.attempts)) break;
      if (s && (!*s || (*s)->record.status != JobStatus::running || (*s)->record.attempts != r.attempts)) {
        ours = false;
        break;
      }
      if (s && *s) job.ver = (*s)->ver;
      continue;
    }
    if (stopping()) {
      ours = false;  // Redis away and we are stopping: the lease lets another worker redo it
      break;
    }
    sleep_s(0.5);
  }
  remove_tree(out / "partial");
  if (!ours) {
    remove_tree(out);
    log_job(r, "late_duplicate_dropped");
    return;
  }
  if (success) {
    // Attempts that vanished before this one left their folders; the result is this one's now.
    for (const auto& e : fs::directory_iterator(dir / "attempts", ec)) {
      if (e.path().filename() != out.filename()) remove_tree(e.path());
    }
    std::vector<std::vector<std::string>> stats = {
        {"HINCRBY", kStats, "runs", "1"},
        {"HINCRBYFLOAT", kStats, "run_seconds", std::to_string(outcome.seconds)},
        {"HINCRBYFLOAT", kStats, "pipeline_seconds", std::to_string(pipeline_seconds)}};
    redis.pipeline(stats, false);
  }
  log_job(r, "finished",
          "\"run_seconds\":" + std::to_string(outcome.seconds) +
              ",\"pipeline_seconds\":" + std::to_string(pipeline_seconds));
}

}  // namespace pdemesh::server
