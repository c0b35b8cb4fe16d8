// What the server tests share: a child process with its output in a log, pdemesh-server on an
// ephemeral loopback port (restartable on the same data folder, for the fault tests), and small
// file, time and port helpers, and the job calls every server test makes. Kept apart from
// test_support.h so that only the tests that talk HTTP pull in httplib.
#pragma once

#include <sys/types.h>

#include <httplib.h>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

namespace pdemesh::test {

double now_s();  // a steady clock, in seconds
void sleep_s(double seconds);
std::string read_bytes(const std::string& path);  // the whole file; empty when unreadable
// A new folder under the system's temporary folder, or an empty path when it cannot be made.
std::filesystem::path make_temp_dir(const std::string& tag);
// A loopback port nobody listens on now (the kernel's choice, released at once).
int free_port();
// The program's path along $PATH, or empty.
std::string find_on_path(const std::string& program);
// A raw loopback connection to `port` whose reads time out after `receive_timeout_seconds`, for
// tests that send exact bytes; -1 when it cannot connect.
int connect_raw(int port, double receive_timeout_seconds);
// What the server answers on `fd`, read until the problem+json body's closing brace, the end of
// the connection or a read timeout.
std::string read_json_answer(int fd);

// A child process whose stdout and stderr are appended to a log file. The destructor kills it.
class ChildProcess {
 public:
  ChildProcess(std::vector<std::string> args, std::string log_path);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // Starts the process and waits up to `deadline_seconds` for a whole line containing `marker` that
  // was written after this start; false if it did not come or the process ended first.
  bool start(const std::string& marker, double deadline_seconds = 20);
  const std::string& found() const { return found_; }  // the rest of the marker's line

  bool alive();
  void signal(int sig);
  void kill9();
  // SIGTERM, then SIGKILL when it has not ended within `grace_seconds`.
  void stop(double grace_seconds = 10);
  // SIGTERM and wait up to `seconds`: the exit code, or -1 if it did not exit by itself in time.
  int terminate(double seconds);
  pid_t pid() const { return pid_; }
  std::string log() const { return read_bytes(log_path_); }

 private:
  std::vector<std::string> args_;
  std::string log_path_;
  pid_t pid_ = -1;
  std::string found_;
};

// pdemesh-server on 127.0.0.1:0 with `data_dir` and `extra` flags (test hooks on unless asked
// otherwise). Each start() writes a new log `log_dir/<data folder's name>.log.<n>` and learns the port from
// it.
class ServerProcess {
 public:
  ServerProcess(std::filesystem::path data_dir, std::filesystem::path log_dir, std::vector<std::string> extra,
                bool test_hooks = true);
  ~ServerProcess();

  bool start(double deadline_seconds = 15);
  bool alive() const { return process_ && process_->alive(); }
  void kill9() {
    if (process_) process_->kill9();
  }
  void stop() {
    if (process_) process_->stop();
  }
  int terminate(double seconds) { return process_ ? process_->terminate(seconds) : -1; }
  pid_t pid() const { return process_ ? process_->pid() : -1; }
  int port() const { return port_; }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port_); }
  std::string log() const { return process_ ? process_->log() : std::string(); }
  // A client of this server with the given read/write timeout and a 5 s connect timeout.
  std::unique_ptr<httplib::Client> client(int timeout_seconds = 30) const;

  static std::string binary();  // the built pdemesh-server

 private:
  std::filesystem::path data_dir_;
  std::filesystem::path log_dir_;
  std::vector<std::string> extra_;
  bool test_hooks_;
  int starts_ = 0;
  int port_ = 0;
  std::unique_ptr<ChildProcess> process_;
};

// What POST /v1/jobs answered. status 0: no answer (transport_error says why and after how long).
struct Upload {
  int status = 0;
  std::string transport_error;
  nlohmann::json body;
  std::string location;
  std::string retry_after;
  std::string content_type;
};
// POSTs `bytes` to /v1/jobs?`query` (no query when empty) as `type`.
Upload post_model(httplib::Client& c, const std::string& bytes, const std::string& query = "levels=2",
                  const std::string& type = "model/gltf-binary", const httplib::Headers& headers = {});
std::string job_id(const Upload& u);  // the accepted job's id, or empty

// GET `path` parsed as JSON (discarded when the body is not JSON); `status` is 0 without an answer.
nlohmann::json get_json(httplib::Client& c, const std::string& path, int* status = nullptr);
// Polls the job every `poll_seconds` until its status is one of `states` or `timeout` seconds
// pass; the last answer either way (so a failure message can show it).
nlohmann::json wait_for(httplib::Client& c, const std::string& id, const std::set<std::string>& states,
                        double timeout, double poll_seconds = 0.05);
nlohmann::json wait_terminal(httplib::Client& c, const std::string& id, double timeout);

// Whether a job or validation child of the server on `data_dir` is still running.
bool child_processes_of(const std::filesystem::path& data_dir);

}  // namespace pdemesh::test
