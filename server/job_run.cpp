#include "server/job_run.h"

#include <signal.h>

#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>

#include "proto/wire.h"

namespace pdemesh::server {

using nlohmann::json;

std::string describe_signal(int sig) {
  const char* abbrev = sigabbrev_np(sig);
  return abbrev ? std::string("SIG") + abbrev : "signal " + std::to_string(sig);
}

Result<UploadInfo> check_upload_in_child(const ServiceOptions& options, const std::string& input_path,
                                         const std::string& test_hook, ServiceMetrics& metrics,
                                         const std::function<bool()>& should_stop) {
  std::vector<std::string> args = {"--validate", input_path};
  if (options.test_hooks) {
    args.push_back("--enable-test-hooks");
    if (!test_hook.empty()) {
      args.push_back("--test-hook");
      args.push_back(test_hook);
    }
  }
  ChildLimits limits;
  limits.memory_bytes = options.job_memory_bytes;
  limits.wall_seconds = options.validate_timeout_seconds;
  limits.cpu_seconds = static_cast<std::uint64_t>(options.validate_timeout_seconds) + 1;
  std::optional<UploadInfo> info;
  std::optional<Error> error;
  const ChildOutcome out = run_child(
      args, limits,
      [&](const std::string& line) {
        json j = json::parse(line, nullptr, false);
        if (!j.is_object()) return;
        const std::string ev = j.value("event", "");
        if (ev == "valid") {
          info = UploadInfo{j.value("format", ""), j.value("vertices", std::uint64_t{0}),
                            j.value("faces", std::uint64_t{0})};
        } else if (ev == "error" && j.contains("error")) {
          error = wire::error_from_json(j["error"].dump());
        }
      },
      should_stop);
  if (out.end == ChildOutcome::End::exited && out.exit_code == 0 && info) return *info;
  if (out.end == ChildOutcome::End::exited && error) return *error;
  if (out.end == ChildOutcome::End::timed_out) {
    return make_error(
        ErrorKind::invalid_input, "model_read_timeout",
        "reading the model took longer than the validation limit; the file is probably malformed");
  }
  if (out.end == ChildOutcome::End::signaled) {
    ++metrics.worker_crashes;
    return make_error(ErrorKind::invalid_input, "model_reader_crashed",
                      "reading the model crashed the reader process (" + describe_signal(out.signal) +
                          "); the file is probably malformed");
  }
  return make_error(ErrorKind::internal, "validation_failed",
                    "the upload could not be validated (worker process unavailable)");
}

std::vector<std::string> run_job_args(const ServiceOptions& options, const std::string& job_dir,
                                      const std::string& out_dir) {
  std::vector<std::string> args = {"--run-job", job_dir};
  if (!out_dir.empty()) {
    args.push_back("--out");
    args.push_back(out_dir);
  }
  if (options.test_hooks) args.push_back("--enable-test-hooks");
  return args;
}

ChildLimits run_job_limits(const ServiceOptions& options) {
  ChildLimits limits;
  limits.memory_bytes = options.job_memory_bytes;
  limits.wall_seconds = options.job_timeout_seconds;
  // CPU time may exceed wall time by the thread count; the wall clock is the real bound.
  limits.cpu_seconds =
      static_cast<std::uint64_t>(options.job_timeout_seconds * std::max(1, options.job_threads)) + 5;
  limits.nice = options.job_nice;
  return limits;
}

Error run_failure(const ChildOutcome& out, const std::optional<Error>& child_error,
                  const ServiceOptions& options, ServiceMetrics& metrics) {
  if (out.end == ChildOutcome::End::timed_out) {
    ++metrics.worker_timeouts;
    return make_error(ErrorKind::too_large, "job_timeout",
                      "the job ran longer than the limit of " +
                          std::to_string(static_cast<long long>(options.job_timeout_seconds)) +
                          " s and was stopped");
  }
  if (out.end == ChildOutcome::End::signaled) {
    ++metrics.worker_crashes;
    if (out.signal == SIGXCPU) {
      return make_error(ErrorKind::too_large, "job_cpu_limit",
                        "the job used more CPU time than its limit and was stopped");
    }
    return make_error(ErrorKind::internal, "worker_crashed",
                      "the worker process running the job was terminated by " + describe_signal(out.signal) +
                          " (a crash or the memory limit); other jobs are unaffected");
  }
  if (child_error) return *child_error;
  if (out.end == ChildOutcome::End::spawn_failed) {
    return make_error(ErrorKind::internal, "worker_spawn_failed",
                      "no worker process could be started for the job");
  }
  return make_error(
      ErrorKind::internal, "worker_failed",
      "the worker process ended with status " + std::to_string(out.exit_code) + " without a result");
}

Error job_store_error(const Status& st) {
  if (!st.ok() && st.error().code == "disk_full") {
    return make_error(ErrorKind::internal, "insufficient_storage",
                      "the server's data folder is full; retry once space is freed");
  }
  return make_error(ErrorKind::internal, "job_store_failed", "the job could not be stored");
}

}  // namespace pdemesh::server
