#include "tests/server_support.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "tests/test_support.h"

namespace pdemesh::test {

namespace fs = std::filesystem;

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void sleep_s(double seconds) { std::this_thread::sleep_for(std::chrono::duration<double>(seconds)); }

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

fs::path make_temp_dir(const std::string& tag) {
  std::string tmpl = (fs::temp_directory_path() / ("pdemesh-" + tag + "-XXXXXX")).string();
  char* made = ::mkdtemp(tmpl.data());
  return made ? fs::path(made) : fs::path();
}

int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  int port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0)
    port = ntohs(a.sin_port);
  ::close(fd);
  return port;
}

std::string find_on_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::stringstream ss(path ? path : "/usr/bin:/usr/local/bin");
  std::string dir;
  while (std::getline(ss, dir, ':')) {
    const fs::path p = fs::path(dir) / program;
    if (!dir.empty() && ::access(p.c_str(), X_OK) == 0) return p.string();
  }
  return {};
}

int connect_raw(int port, double receive_timeout_seconds) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    if (fd >= 0) ::close(fd);
    return -1;
  }
  const auto whole = static_cast<long>(receive_timeout_seconds);
  timeval tv{whole, static_cast<long>((receive_timeout_seconds - static_cast<double>(whole)) * 1e6)};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  return fd;
}

std::string read_json_answer(int fd) {
  std::string answer;
  char buf[4096];
  while (answer.find('}') == std::string::npos) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    answer.append(buf, static_cast<std::size_t>(n));
  }
  return answer;
}

ChildProcess::ChildProcess(std::vector<std::string> args, std::string log_path)
    : args_(std::move(args)), log_path_(std::move(log_path)) {}

ChildProcess::~ChildProcess() { kill9(); }

bool ChildProcess::start(const std::string& marker, double deadline_seconds) {
  std::vector<char*> argv;
  for (auto& a : args_) argv.push_back(a.data());
  argv.push_back(nullptr);
  // Only what this start writes counts: a restarted process appends to the same log.
  const std::size_t before = read_bytes(log_path_).size();
  pid_ = ::fork();
  if (pid_ == 0) {
    const int fd = ::open(log_path_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      ::dup2(fd, 2);
      ::dup2(fd, 1);
    }
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  if (pid_ < 0) return false;
  const double deadline = now_s() + deadline_seconds;
  while (now_s() < deadline) {
    const std::string log = read_bytes(log_path_);
    const auto at = log.find(marker, before);
    if (at != std::string::npos && log.find('\n', at) != std::string::npos) {
      found_ = log.substr(at + marker.size(), log.find('\n', at) - at - marker.size());
      return true;
    }
    if (!alive()) return false;
    sleep_s(0.02);
  }
  return false;
}

bool ChildProcess::alive() {
  if (pid_ <= 0) return false;
  if (::waitpid(pid_, nullptr, WNOHANG) == 0) return true;
  pid_ = -1;
  return false;
}

void ChildProcess::signal(int sig) {
  if (pid_ > 0) ::kill(pid_, sig);
}

void ChildProcess::kill9() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

void ChildProcess::stop(double grace_seconds) {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGTERM);
  for (const double deadline = now_s() + grace_seconds; now_s() < deadline;) {
    if (::waitpid(pid_, nullptr, WNOHANG) == pid_) {
      pid_ = -1;
      return;
    }
    sleep_s(0.025);
  }
  kill9();
}

int ChildProcess::terminate(double seconds) {
  if (pid_ <= 0) return -1;
  ::kill(pid_, SIGTERM);
  int status = 0;
  for (const double deadline = now_s() + seconds; now_s() < deadline;) {
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    sleep_s(0.02);
  }
  kill9();
  return -1;
}

ServerProcess::ServerProcess(fs::path data_dir, fs::path log_dir, std::vector<std::string> extra,
                             bool test_hooks)
    : data_dir_(std::move(data_dir)),
      log_dir_(std::move(log_dir)),
      extra_(std::move(extra)),
      test_hooks_(test_hooks) {}

ServerProcess::~ServerProcess() { stop(); }

std::string ServerProcess::binary() { return binary_dir() + "/pdemesh-server"; }

bool ServerProcess::start(double deadline_seconds) {
  std::vector<std::string> args = {binary(), "--listen", "127.0.0.1:0", "--data", data_dir_.string()};
  if (test_hooks_) args.push_back("--enable-test-hooks");
  args.insert(args.end(), extra_.begin(), extra_.end());
  // Named after the data folder, so that servers sharing a log folder keep their logs apart.
  const std::string log =
      (log_dir_ / (data_dir_.filename().string() + ".log." + std::to_string(++starts_))).string();
  if (process_) process_->kill9();
  process_ = std::make_unique<ChildProcess>(std::move(args), log);
  port_ = 0;
  if (!process_->start("pdemesh-server listening on http://127.0.0.1:", deadline_seconds)) return false;
  port_ = std::atoi(process_->found().c_str());
  return port_ > 0;
}

std::unique_ptr<httplib::Client> ServerProcess::client(int timeout_seconds) const {
  auto c = std::make_unique<httplib::Client>("127.0.0.1", port_);
  c->set_connection_timeout(5, 0);
  c->set_read_timeout(timeout_seconds, 0);
  c->set_write_timeout(timeout_seconds, 0);
  return c;
}

Upload post_model(httplib::Client& c, const std::string& bytes, const std::string& query,
                  const std::string& type, const httplib::Headers& headers) {
  Upload u;
  const double t0 = now_s();
  auto r = c.Post(("/v1/jobs" + (query.empty() ? "" : "?" + query)).c_str(), headers, bytes, type.c_str());
  if (!r) {
    u.transport_error = httplib::to_string(r.error()) + " after " + std::to_string(now_s() - t0) + " s";
    return u;
  }
  u.status = r->status;
  u.body = nlohmann::json::parse(r->body, nullptr, false);
  u.location = r->get_header_value("Location");
  u.retry_after = r->get_header_value("Retry-After");
  u.content_type = r->get_header_value("Content-Type");
  return u;
}

std::string job_id(const Upload& u) { return u.body.is_object() ? u.body.value("id", "") : ""; }

nlohmann::json get_json(httplib::Client& c, const std::string& path, int* status) {
  auto r = c.Get(path.c_str());
  if (status) *status = r ? r->status : 0;
  if (!r) return nlohmann::json();
  return nlohmann::json::parse(r->body, nullptr, false);
}

nlohmann::json wait_for(httplib::Client& c, const std::string& id, const std::set<std::string>& states,
                        double timeout, double poll_seconds) {
  nlohmann::json j;
  for (const double deadline = now_s() + timeout; now_s() < deadline;) {
    j = get_json(c, "/v1/jobs/" + id);
    if (j.is_object() && states.count(j.value("status", ""))) return j;
    sleep_s(poll_seconds);
  }
  return j;
}

nlohmann::json wait_terminal(httplib::Client& c, const std::string& id, double timeout) {
  return wait_for(c, id, {"succeeded", "failed", "canceled"}, timeout);
}

bool child_processes_of(const fs::path& data_dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator("/proc", ec)) {
    const std::string cmdline = read_bytes((e.path() / "cmdline").string());
    if ((cmdline.find("--run-job") != std::string::npos || cmdline.find("--validate") != std::string::npos) &&
        cmdline.find(data_dir.string()) != std::string::npos)
      return true;
  }
  return false;
}

}  // namespace pdemesh::test
