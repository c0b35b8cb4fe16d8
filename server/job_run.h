// What the end of a child process means, shared by the embedded job manager and the Redis worker:
// the upload check (worker.h --validate) and the failure reason of a job run, so both modes give
// the same codes for the same crash, timeout or limit.
#pragma once

#include <functional>
#include <optional>
#include <string>

#include "core/status.h"
#include "server/job_service.h"
#include "server/worker.h"

namespace pdemesh::server {

// "SIGSEGV", or "signal N" when the signal has no name.
std::string describe_signal(int sig);

// Runs the upload check in a child with the service's limits; the counts or the reader's error.
// `should_stop` ends the child early (the service is stopping).
Result<UploadInfo> check_upload_in_child(const ServiceOptions& options, const std::string& input_path,
                                         const std::string& test_hook, ServiceMetrics& metrics,
                                         const std::function<bool()>& should_stop);

// The arguments and limits of a job run (worker.h --run-job); `out_dir` empty = the job folder.
std::vector<std::string> run_job_args(const ServiceOptions& options, const std::string& job_dir,
                                      const std::string& out_dir);
ChildLimits run_job_limits(const ServiceOptions& options);

// The error a failed run ends with (anything but a clean exit with "done"); counts crashes and
// timeouts in `metrics`.
Error run_failure(const ChildOutcome& out, const std::optional<Error>& child_error,
                  const ServiceOptions& options, ServiceMetrics& metrics);

// The error of a job that could not be stored: insufficient_storage (507) when the data folder's
// file system is full (`st` failed with disk_full), job_store_failed otherwise.
Error job_store_error(const Status& st);

}  // namespace pdemesh::server
