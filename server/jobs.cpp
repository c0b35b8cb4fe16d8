#include "server/jobs.h"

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

Error canceled_error(bool running) {
  return make_error(ErrorKind::canceled, "job_canceled",
                    running ? "the job was canceled by its owner while it was running"
                            : "the job was canceled by its owner before it started");
}

}  // namespace

JobManager::JobManager(ServiceOptions options) : options_(std::move(options)) {}

JobManager::~JobManager() { stop(); }

std::string JobManager::job_dir(const std::string& id) const {
  return (fs::path(options_.data_dir) / "jobs" / id).string();
}

JobFolders JobManager::folders(const JobRecord& job) const {
  const fs::path dir = job_dir(job.id);
  return {dir, dir / "result", dir / "partial"};
}

std::string JobManager::staging_dir(const std::string& id) const {
  return server::staging_dir(options_.data_dir, id);
}

bool JobManager::persist(const JobRecord& record) {
  const Status st =
      write_file_atomic((fs::path(job_dir(record.id)) / "state.json").string(), wire::job_store_json(record));
  // A state that could not be written (a full disk) is written again by the janitor once it can
  // be; meanwhile the old state.json stays whole, and the memory holds the truth.
  if (!st.ok()) {
    unpersisted_.insert(record.id);
    log_job(record, "persist_failed", "\"reason\":" + json_string(st.error().code));
  } else {
    unpersisted_.erase(record.id);
  }
  return st.ok();
}

void JobManager::notify() {
  ++version_;
  changed_.notify_all();
}

Status JobManager::open() {
  const fs::path jobs = fs::path(options_.data_dir) / "jobs";
  std::error_code ec;
  fs::create_directories(jobs, ec);
  if (ec || !fs::is_directory(jobs, ec)) {
    return make_error(ErrorKind::invalid_option, "data_dir_unusable",
                      "the data folder cannot be created or is not a folder");
  }
  std::vector<std::shared_ptr<Job>> loaded;
  std::size_t requeued = 0, interrupted = 0, completed = 0, dropped = 0;
  for (const auto& entry : fs::directory_iterator(jobs, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(".tmp-", 0) == 0 || name.rfind(".trash-", 0) == 0) {
      remove_tree(entry.path());  // an upload or a deletion that a stop interrupted
      continue;
    }
    if (!is_job_id(name) || !entry.is_directory()) continue;
    const auto text = read_file((entry.path() / "state.json").string(), 16 << 20);
    auto parsed = text ? wire::job_from_store_json(*text) : Result<JobRecord>(Error{});
    if (!parsed.ok() || parsed->id != name) {
      log_line("store", "\"event\":\"unreadable_job_removed\",\"job\":" + json_string(name));
      remove_tree(entry.path());
      ++dropped;
      continue;
    }
    JobRecord r = std::move(*parsed);
    remove_tree(entry.path() / "result.tmp");
    // Temporary files of atomic writes that a kill -9 cut short (core/atomic_file.h names them).
    for (const auto& file : fs::directory_iterator(entry.path(), ec)) {
      if (file.path().filename().string().find(".tmp-") != std::string::npos) remove_tree(file.path());
    }
    bool changed = false;
    if (r.status == JobStatus::running) {
      changed = true;
      if (fs::exists(entry.path() / "result" / "manifest.json", ec)) {
        // The result folder is renamed into place only when complete: the stop hit between the
        // rename and the state write, so the job did finish.
        r.status = JobStatus::succeeded;
        r.progress = 100;
        if (r.finished_at_ms == 0) r.finished_at_ms = now_ms();
        r.textures = result_textures(entry.path() / "result");
        ++completed;
      } else if (r.attempts >= options_.max_attempts) {
        r.status = JobStatus::failed;
        r.error = make_error(ErrorKind::internal, "job_interrupted",
                             "the server stopped while this job was running, " + std::to_string(r.attempts) +
                                 " time(s); it was not retried again");
        r.finished_at_ms = now_ms();
        remove_tree(entry.path() / "result");
        ++interrupted;
      } else {
        r.status = JobStatus::queued;
        r.stage.clear();
        r.progress = 0;
        r.levels.clear();
        r.textures.clear();
        ++requeued;
      }
    }
    if (r.status != JobStatus::succeeded) remove_tree(entry.path() / "result");
    remove_tree(entry.path() / "partial");
    if (r.status == JobStatus::queued && (!r.levels.empty() || !r.textures.empty())) {
      r.levels.clear();
      r.textures.clear();
      changed = true;
    }
    if (changed && !persist(r)) {
      return make_error(ErrorKind::internal, "data_dir_unwritable", "the job store cannot be written");
    }
    auto job = std::make_shared<Job>();
    job->record = std::move(r);
    loaded.push_back(std::move(job));
  }
  std::sort(loaded.begin(), loaded.end(),
            [](const auto& a, const auto& b) { return a->record.created_at_ms < b->record.created_at_ms; });
  std::lock_guard lock(mutex_);
  for (auto& job : loaded) {
    const JobRecord& r = job->record;
    if (!r.idempotency_key.empty()) idempotency_[{r.owner, r.idempotency_key}] = r.id;
    if (r.status == JobStatus::queued) queue_.push_back(r.id);
    jobs_[r.id] = job;
  }
  log_line("store",
           "\"event\":\"opened\",\"jobs\":" + std::to_string(jobs_.size()) +
               ",\"queued\":" + std::to_string(queue_.size()) + ",\"requeued\":" + std::to_string(requeued) +
               ",\"interrupted\":" + std::to_string(interrupted) +
               ",\"completed\":" + std::to_string(completed) + ",\"dropped\":" + std::to_string(dropped));
  return Status::success();
}

void JobManager::start() {
  for (int i = 0; i < std::max(1, options_.workers); ++i) threads_.emplace_back([this] { worker_loop(); });
  threads_.emplace_back([this] { janitor_loop(); });
}

void JobManager::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
    notify();
  }
  queue_cv_.notify_all();
  validation_cv_.notify_all();
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
}

bool JobManager::accepting() const {
  std::lock_guard lock(mutex_);
  return !stopping_ && queue_.size() + reserved_ < static_cast<std::size_t>(options_.queue_size);
}

bool JobManager::stopping() const {
  std::lock_guard lock(mutex_);
  return stopping_;
}

bool JobManager::try_reserve() {
  std::lock_guard lock(mutex_);
  if (stopping_ || queue_.size() + reserved_ >= static_cast<std::size_t>(options_.queue_size)) return false;
  ++reserved_;
  return true;
}

void JobManager::release_reservation() {
  std::lock_guard lock(mutex_);
  if (reserved_ > 0) --reserved_;
}

int JobManager::retry_after_seconds() const {
  std::lock_guard lock(mutex_);
  if (runs_ == 0) return 5;
  const double avg = run_seconds_sum_ / static_cast<double>(runs_);
  const double est = avg * static_cast<double>(queue_.size() + 1) / std::max(1, options_.workers);
  return static_cast<int>(std::clamp(est, 1.0, 300.0));
}

Result<UploadInfo> JobManager::validate_upload(const std::string& input_path, const std::string& test_hook) {
  // Bounded: twenty concurrent uploads must not become twenty decoder processes at once, each
  // allowed job_memory_bytes.
  {
    std::unique_lock lock(mutex_);
    validation_cv_.wait(lock,
                        [&] { return stopping_ || validations_ < std::max(1, options_.max_validations); });
    ++validations_;
  }
  struct Release {
    JobManager* self;
    ~Release() {
      {
        std::lock_guard lock(self->mutex_);
        --self->validations_;
      }
      self->validation_cv_.notify_one();
    }
  } release{this};
  return check_upload_in_child(options_, input_path, test_hook, metrics_, [this] {
    std::lock_guard lock(mutex_);
    return stopping_;
  });
}

void JobManager::discard_staging(const std::string& id) { remove_tree(staging_dir(id)); }

Status JobManager::commit(JobRecord record) {
  const fs::path staging = staging_dir(record.id);
  json spec = {{"options", json::parse(record.options.to_json())},
               {"threads", options_.job_threads},
               {"test_hook", record.test_hook}};
  Status written = write_file_atomic((staging / "job.json").string(), spec.dump(2));
  if (written.ok())
    written = write_file_atomic((staging / "state.json").string(), wire::job_store_json(record));
  if (!written.ok()) {
    discard_staging(record.id);
    release_reservation();
    return job_store_error(written);
  }
  std::unique_lock lock(mutex_);
  if (!record.idempotency_key.empty() && idempotency_.count({record.owner, record.idempotency_key})) {
    lock.unlock();
    discard_staging(record.id);
    release_reservation();
    return make_error(ErrorKind::invalid_option, "idempotency_key_in_use",
                      "another request with this Idempotency-Key created a job first");
  }
  std::error_code ec;
  fs::rename(staging, job_dir(record.id), ec);
  if (ec) {
    lock.unlock();
    discard_staging(record.id);
    release_reservation();
    return job_store_error(Status::success());
  }
  sync_directory((fs::path(options_.data_dir) / "jobs").string());
  if (reserved_ > 0) --reserved_;
  if (!record.idempotency_key.empty()) idempotency_[{record.owner, record.idempotency_key}] = record.id;
  queue_.push_back(record.id);
  auto job = std::make_shared<Job>();
  job->record = std::move(record);
  log_job(job->record, "queued", "\"input_bytes\":" + std::to_string(job->record.input_bytes));
  jobs_[job->record.id] = job;
  ++metrics_.jobs_created;
  notify();
  lock.unlock();
  queue_cv_.notify_one();
  return Status::success();
}

std::optional<JobRecord> JobManager::get(const std::string& id, const std::string& owner) const {
  std::lock_guard lock(mutex_);
  auto it = jobs_.find(id);
  if (it == jobs_.end() || it->second->record.owner != owner) return std::nullopt;
  return it->second->record;
}

std::optional<std::string> JobManager::find_idempotent(const std::string& owner,
                                                       const std::string& key) const {
  std::lock_guard lock(mutex_);
  auto it = idempotency_.find({owner, key});
  if (it == idempotency_.end() || !jobs_.count(it->second)) return std::nullopt;
  return it->second;
}

std::optional<std::string> JobManager::level_path(const JobRecord& job, int level) const {
  return served_level_path(job, folders(job), level);
}

std::optional<std::string> JobManager::stream_path(const JobRecord& job) const {
  return served_stream_path(job, folders(job));
}

std::optional<std::string> JobManager::texture_path(const JobRecord& job, const std::string& file) const {
  return served_texture_path(job, folders(job), file);
}

std::optional<std::string> JobManager::input_path(const JobRecord& job) const {
  return stored_input_path(folders(job));
}

std::string JobManager::stored_manifest(const JobRecord& job) const {
  return server::stored_manifest(job, folders(job));
}

std::optional<std::string> JobManager::stored_report(const JobRecord& job) const {
  return server::stored_report(job, folders(job));
}

std::int64_t JobManager::expires_at_ms(const JobRecord& job) const {
  return result_expiry_ms(job, options_.result_ttl_seconds);
}

void JobManager::remove_job_files(const std::string& id) {
  const fs::path dir = job_dir(id);
  const fs::path trash = fs::path(options_.data_dir) / "jobs" / (".trash-" + id);
  std::error_code ec;
  fs::rename(dir, trash, ec);  // one atomic step: the job is gone even if the removal is cut short
  remove_tree(ec ? dir : trash);
}

JobManager::DeleteOutcome JobManager::cancel_or_delete(const std::string& id, const std::string& owner,
                                                       JobRecord* after) {
  std::unique_lock lock(mutex_);
  auto it = jobs_.find(id);
  if (it == jobs_.end() || it->second->record.owner != owner) return DeleteOutcome::not_found;
  Job& job = *it->second;
  JobRecord& r = job.record;
  if (r.status == JobStatus::queued || r.status == JobStatus::running) {
    const bool running = r.status == JobStatus::running;
    if (!running) queue_.erase(std::remove(queue_.begin(), queue_.end(), id), queue_.end());
    job.cancel_requested = true;
    r.status = JobStatus::canceled;
    r.error = canceled_error(running);
    r.finished_at_ms = now_ms();
    persist(r);
    log_job(r, "canceled");
    notify();
    if (after) *after = r;
    return DeleteOutcome::canceled;
  }
  if (!r.idempotency_key.empty()) idempotency_.erase({r.owner, r.idempotency_key});
  log_job(r, "deleted");
  jobs_.erase(it);
  notify();
  lock.unlock();
  remove_job_files(id);
  return DeleteOutcome::deleted;
}

std::uint64_t JobManager::version() const {
  std::lock_guard lock(mutex_);
  return version_;
}

std::uint64_t JobManager::wait_change(std::uint64_t version, double timeout_seconds) const {
  std::unique_lock lock(mutex_);
  changed_.wait_for(lock, std::chrono::duration<double>(timeout_seconds),
                    [&] { return version_ != version || stopping_; });
  return version_;
}

JobManager::Snapshot JobManager::snapshot() const {
  std::lock_guard lock(mutex_);
  Snapshot s;
  for (JobStatus st : {JobStatus::queued, JobStatus::running, JobStatus::succeeded, JobStatus::failed,
                       JobStatus::canceled}) {
    s.jobs_by_status[wire::to_string(st)] = 0;
  }
  for (const auto& [id, job] : jobs_) ++s.jobs_by_status[wire::to_string(job->record.status)];
  s.queue_depth = queue_.size();
  s.reserved = reserved_;
  s.busy_workers = busy_;
  s.stage_seconds = stage_seconds_;
  s.run_seconds_sum = run_seconds_sum_;
  s.pipeline_seconds_sum = pipeline_seconds_sum_;
  s.runs = runs_;
  return s;
}

void JobManager::worker_loop() {
  while (true) {
    std::string id;
    {
      std::unique_lock lock(mutex_);
      queue_cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      id = queue_.front();
      queue_.pop_front();
    }
    run_one(id);
  }
}

void JobManager::run_one(const std::string& id) {
  std::shared_ptr<Job> job;
  {
    std::lock_guard lock(mutex_);
    auto it = jobs_.find(id);
    if (it == jobs_.end() || it->second->record.status != JobStatus::queued) return;
    job = it->second;
    JobRecord& r = job->record;
    r.status = JobStatus::running;
    ++r.attempts;
    r.started_at_ms = now_ms();
    r.stage.clear();
    r.progress = 0;
    r.levels.clear();
    r.textures.clear();
    r.error.reset();
    persist(r);  // attempts are counted before the run, so a crash loop cannot run forever
    log_job(r, "started");
    ++busy_;
    notify();
  }
  const fs::path dir = job_dir(id);
  remove_tree(dir / "partial");
  remove_tree(dir / "result.tmp");

  const std::vector<std::string> args = run_job_args(options_, dir.string(), {});
  const ChildLimits limits = run_job_limits(options_);
  std::optional<Error> child_error;
  bool done = false;
  double pipeline_seconds = 0;
  std::string stage;
  double stage_t0 = monotonic_seconds();
  const ChildOutcome out = run_child(
      args, limits,
      [&](const std::string& line) {
        json j = json::parse(line, nullptr, false);
        if (!j.is_object()) return;
        const std::string ev = j.value("event", "");
        std::lock_guard lock(mutex_);
        JobRecord& r = job->record;
        if (ev == "error" && j.contains("error")) {
          child_error = wire::error_from_json(j["error"].dump());
          return;
        }
        if (ev == "done") {
          done = true;
          pipeline_seconds = j.value("pipeline_seconds", 0.0);
          return;
        }
        if (r.status != JobStatus::running) return;  // canceled meanwhile
        if (ev == "progress") {
          const std::string s = j.value("stage", "");
          if (s != stage) {
            const double now = monotonic_seconds();
            if (!stage.empty()) {
              auto& acc = stage_seconds_[stage];
              acc.first += now - stage_t0;
              ++acc.second;
            }
            stage = s;
            stage_t0 = now;
            r.stage = s;
            r.progress = std::clamp(j.value("percent", 0.0), 0.0, 100.0);
            persist(r);
          } else {
            r.progress = std::clamp(j.value("percent", 0.0), 0.0, 100.0);
          }
          notify();
        } else if (ev == "textures" && j.contains("textures") && r.levels.empty()) {
          r.textures = wire::textures_from_json(j["textures"].dump());
          persist(r);
          notify();
        } else if (ev == "level") {
          r.levels.push_back({j.value("level", 0), j.value("vertices", std::uint64_t{0}),
                              j.value("faces", std::uint64_t{0}), j.value("bytes", std::uint64_t{0})});
          persist(r);
          notify();
        }
      },
      [&] {
        std::lock_guard lock(mutex_);
        return job->cancel_requested || stopping_;
      });

  std::lock_guard lock(mutex_);
  --busy_;
  JobRecord& r = job->record;
  if (!stage.empty()) {
    auto& acc = stage_seconds_[stage];
    acc.first += monotonic_seconds() - stage_t0;
    ++acc.second;
  }
  r.run_seconds = out.seconds;
  r.pipeline_seconds = pipeline_seconds;
  if (job->cancel_requested) {
    remove_tree(dir / "partial");
    remove_tree(dir / "result.tmp");
    persist(r);
    notify();
    return;
  }
  if (stopping_ && !(out.end == ChildOutcome::End::exited && out.exit_code == 0 && done)) {
    // An orderly shutdown interrupted the run: it is queued again and does not count as an attempt.
    r.status = JobStatus::queued;
    --r.attempts;
    r.stage.clear();
    r.progress = 0;
    r.levels.clear();
    r.textures.clear();
    remove_tree(dir / "partial");
    remove_tree(dir / "result.tmp");
    persist(r);
    log_job(r, "requeued_on_shutdown");
    notify();
    return;
  }
  if (out.end == ChildOutcome::End::exited && out.exit_code == 0 && done) {
    std::error_code ec;
    remove_tree(dir / "result");
    fs::rename(dir / "result.tmp", dir / "result", ec);
    if (!ec) {
      sync_directory(dir.string());
      r.textures = result_textures(dir / "result");
      r.status = JobStatus::succeeded;
      r.progress = 100;
      r.stage = "done";
      ++runs_;
      run_seconds_sum_ += out.seconds;
      pipeline_seconds_sum_ += pipeline_seconds;
    } else {
      r.status = JobStatus::failed;
      r.error = make_error(ErrorKind::internal, "result_store_failed",
                           "the job's result could not be moved into the store");
    }
  } else {
    r.status = JobStatus::failed;
    r.error = run_failure(out, child_error, options_, metrics_);
    remove_tree(dir / "result.tmp");
  }
  remove_tree(dir / "partial");
  r.finished_at_ms = now_ms();
  persist(r);
  log_job(r, "finished",
          "\"run_seconds\":" + std::to_string(out.seconds) +
              ",\"pipeline_seconds\":" + std::to_string(pipeline_seconds));
  notify();
}

void JobManager::janitor_loop() {
  // Sweep often enough that a short TTL (tests) is honoured within about half of it.
  const double interval = std::clamp(static_cast<double>(options_.result_ttl_seconds) / 2, 0.2, 60.0);
  while (true) {
    std::vector<std::string> expired;
    {
      std::unique_lock lock(mutex_);
      if (unpersisted_.empty()) {
        changed_.wait_for(lock, std::chrono::duration<double>(interval),
                          [&] { return stopping_ || !unpersisted_.empty(); });
      } else {
        changed_.wait_for(lock, std::chrono::duration<double>(std::min(interval, 2.0)),
                          [&] { return stopping_; });
      }
      if (stopping_) return;
      const std::int64_t now = now_ms();
      for (auto it = jobs_.begin(); it != jobs_.end();) {
        const JobRecord& r = it->second->record;
        const std::int64_t exp = expires_at_ms(r);
        if (exp > 0 && exp <= now) {
          if (!r.idempotency_key.empty()) idempotency_.erase({r.owner, r.idempotency_key});
          log_job(r, "expired");
          expired.push_back(it->first);
          it = jobs_.erase(it);
        } else {
          ++it;
        }
      }
      if (!expired.empty()) notify();
      // States a full disk kept from being written, now that there may be room again.
      const std::set<std::string> retry = unpersisted_;
      for (const auto& id : retry) {
        auto it = jobs_.find(id);
        if (it == jobs_.end()) {
          unpersisted_.erase(id);
        } else if (persist(it->second->record)) {
          log_job(it->second->record, "persisted_after_retry");
        }
      }
    }
    for (const auto& id : expired) remove_job_files(id);
  }
}

}  // namespace pdemesh::server
