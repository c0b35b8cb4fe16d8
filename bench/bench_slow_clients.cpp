// Benchmark of pdemesh-server under slow and many clients (issue 17, item 3; prints figures, never
// a test): N connections that trickle request heads or bodies (re-opened whenever the server cuts
// one, so the pressure stays), M open SSE streams on a running job, and meanwhile a probe that
// times GET /healthz and a small upload every half second on fresh connections. Also: when an
// idle keep-alive connection is closed, and the server's memory and threads before and during.
// Usage: bench_slow_clients [--server PATH] [--trickle N] [--sse M] [--seconds S]
//                           [--server-arg ARG ...]
// The server binary defaults to pdemesh-server beside this executable.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace fs = std::filesystem;

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// A field of /proc/PID/status ("VmRSS" in KiB, "Threads").
long proc_status(pid_t pid, const std::string& key) {
  std::istringstream in(read_bytes("/proc/" + std::to_string(pid) + "/status"));
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) return std::atol(line.c_str() + key.size() + 1);
  }
  return -1;
}

// utime + stime of a process (all its threads), from /proc/PID/stat.
double proc_cpu_seconds(pid_t pid) {
  const std::string stat = read_bytes("/proc/" + std::to_string(pid) + "/stat");
  const auto close = stat.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream in(stat.substr(close + 2));
  std::string field;
  double ticks = 0;
  for (int i = 3; i <= 15 && in >> field; ++i) {
    if (i == 14 || i == 15) ticks += std::atof(field.c_str());
  }
  return ticks / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

std::string tetra_obj(int i) {
  const double s = 1.0 + i * 0.001;
  std::ostringstream o;
  o << "v 0 0 0\nv " << s << " 0 0\nv 0 " << s << " 0\nv 0 0 " << s
    << "\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  return o.str();
}

int connect_to(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK);
  return fd;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5))];
}

struct Conn {
  int fd = -1;
  enum Kind { head, body, sse } kind = head;
  double opened = 0;
  double next_send = 0;
  bool got_408 = false;
};

}  // namespace

int main(int argc, char** argv) {
  std::string server = (fs::path(argv[0]).parent_path() / "pdemesh-server").string();
  int trickle = 1000, sse = 500;
  double seconds = 40;
  std::vector<std::string> server_args;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--server" && i + 1 < argc)
      server = argv[++i];
    else if (a == "--trickle" && i + 1 < argc)
      trickle = std::atoi(argv[++i]);
    else if (a == "--sse" && i + 1 < argc)
      sse = std::atoi(argv[++i]);
    else if (a == "--seconds" && i + 1 < argc)
      seconds = std::atof(argv[++i]);
    else if (a == "--server-arg" && i + 1 < argc)
      server_args.push_back(argv[++i]);
    else {
      std::fprintf(stderr,
                   "usage: bench_slow_clients [--server PATH] [--trickle N] [--sse M] [--seconds S]\n");
      return 2;
    }
  }
  ::signal(SIGPIPE, SIG_IGN);
  struct rlimit files {};
  ::getrlimit(RLIMIT_NOFILE, &files);
  files.rlim_cur = files.rlim_max;
  ::setrlimit(RLIMIT_NOFILE, &files);

  std::string tmpl = (fs::temp_directory_path() / "pdemesh-bench-slow-XXXXXX").string();
  if (!::mkdtemp(tmpl.data())) return 1;
  const fs::path dir = tmpl;
  const std::string log = (dir / "server.log").string();
  std::vector<std::string> args = {server,      "--listen", "127.0.0.1:0",  "--data", (dir / "data").string(),
                                   "--workers", "1",        "--queue-size", "1024",   "--enable-test-hooks"};
  args.insert(args.end(), server_args.begin(), server_args.end());
  std::vector<char*> av;
  for (auto& a : args) av.push_back(a.data());
  av.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) ::dup2(fd, 2);
    ::execv(av[0], av.data());
    ::_exit(127);
  }
  int port = 0;
  const std::string marker = "pdemesh-server listening on http://127.0.0.1:";
  for (const double deadline = now_s() + 15; now_s() < deadline && port == 0;) {
    const std::string text = read_bytes(log);
    const auto at = text.find(marker);
    if (at != std::string::npos && text.find('\n', at) != std::string::npos)
      port = std::atoi(text.c_str() + at + marker.size());
    else
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (port == 0) {
    std::fprintf(stderr, "server did not start:\n%s\n", read_bytes(log).c_str());
    return 1;
  }
  std::printf("server %s (pid %d, port %d); %d trickling connections, %d SSE streams, %.0f s\n",
              server.c_str(), pid, port, trickle, sse, seconds);

  // A job that runs for the whole benchmark: the SSE streams follow it.
  httplib::Client setup("127.0.0.1", port);
  setup.set_read_timeout(30, 0);
  auto job = setup.Post("/v1/jobs?levels=1", {{"X-Pdemesh-Test-Hook", "sleep=3600000"}}, tetra_obj(0),
                        "application/octet-stream");
  if (!job || job->status != 202) {
    std::fprintf(stderr, "cannot create the job\n");
    ::kill(pid, SIGKILL);
    return 1;
  }
  const std::string job_id = nlohmann::json::parse(job->body).value("id", "");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const long rss0 = proc_status(pid, "VmRSS");
  const long threads0 = proc_status(pid, "Threads");

  // Idle keep-alive: one request, then silence; when does the server close?
  std::atomic<double> keepalive_closed_after{-1};
  std::thread idle([&] {
    const int fd = connect_to(port);
    const std::string req = "GET /healthz HTTP/1.1\r\nHost: bench\r\n\r\n";
    ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
    const double t0 = now_s();
    char buf[4096];
    bool answered = false;
    double answered_at = 0;
    while (now_s() - t0 < 120) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n > 0 && !answered) {
        answered = true;
        answered_at = now_s();
      } else if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
        if (answered) keepalive_closed_after = now_s() - answered_at;
        break;
      } else if (n < 0) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
    ::close(fd);
  });

  const int ep = ::epoll_create1(EPOLL_CLOEXEC);
  std::vector<Conn> conns(static_cast<std::size_t>(trickle + sse));
  const std::string body_head =
      "POST /v1/jobs?levels=1 HTTP/1.1\r\nHost: bench\r\nContent-Type: application/octet-stream\r\n"
      "Content-Length: 1000000\r\n\r\n";
  const std::string sse_req = "GET /v1/jobs/" + job_id + "/events HTTP/1.1\r\nHost: bench\r\n\r\n";
  std::size_t cuts_head = 0, cuts_body = 0, got_408 = 0, sse_lost = 0, connect_failures = 0;
  std::vector<double> body_lifetimes, head_lifetimes;
  auto open_conn = [&](std::size_t i) {
    Conn& c = conns[i];
    c.kind = i < static_cast<std::size_t>(trickle) ? (i % 2 ? Conn::body : Conn::head) : Conn::sse;
    c.fd = connect_to(port);
    c.opened = now_s();
    c.next_send = c.opened + 1;
    c.got_408 = false;
    if (c.fd < 0) {
      ++connect_failures;
      return;
    }
    const std::string first = c.kind == Conn::sse    ? sse_req
                              : c.kind == Conn::body ? body_head
                                                     : "POST /v1/jobs HTTP/1.1\r\n";
    ::send(c.fd, first.data(), first.size(), MSG_NOSIGNAL);
    epoll_event ev{};
    ev.events = EPOLLIN | EPOLLRDHUP;
    ev.data.u64 = i;
    ::epoll_ctl(ep, EPOLL_CTL_ADD, c.fd, &ev);
  };
  auto close_conn = [&](std::size_t i) {
    Conn& c = conns[i];
    if (c.fd < 0) return;
    const double life = now_s() - c.opened;
    if (c.kind == Conn::head) {
      ++cuts_head;
      head_lifetimes.push_back(life);
    } else if (c.kind == Conn::body) {
      ++cuts_body;
      body_lifetimes.push_back(life);
    } else {
      ++sse_lost;
    }
    got_408 += c.got_408;
    ::epoll_ctl(ep, EPOLL_CTL_DEL, c.fd, nullptr);
    ::close(c.fd);
    c.fd = -1;
  };
  const double cpu0 = proc_cpu_seconds(pid);
  const double t_open0 = now_s();
  for (std::size_t i = 0; i < conns.size(); ++i) open_conn(i);
  const double t_opened = now_s() - t_open0;
  // The probe starts once they are all open and the server has taken them (what is measured is
  // a server holding them, not the burst of 1,500 connects); it does see the mass cut-offs.
  std::this_thread::sleep_for(std::chrono::seconds(1));

  // The probe: fresh connections, as a health checker and a new user would make them.
  std::vector<double> health_ms, upload_ms;
  double health_worst_at = 0, upload_worst_at = 0;
  std::size_t health_fail = 0, upload_fail = 0;
  std::atomic<bool> done{false};
  long rss_peak = rss0, threads_peak = threads0;
  std::thread probe([&] {
    int k = 1;
    while (!done) {
      {
        httplib::Client c("127.0.0.1", port);
        c.set_connection_timeout(30, 0);
        c.set_read_timeout(30, 0);
        const double t0 = now_s();
        auto r = c.Get("/healthz");
        if (r && r->status == 200) {
          health_ms.push_back((now_s() - t0) * 1e3);
          if (health_ms.back() >= *std::max_element(health_ms.begin(), health_ms.end()))
            health_worst_at = t0 - t_open0;
        } else {
          ++health_fail;
        }
      }
      {
        httplib::Client c("127.0.0.1", port);
        c.set_connection_timeout(30, 0);
        c.set_read_timeout(30, 0);
        const double t0 = now_s();
        auto r = c.Post("/v1/jobs?levels=1", tetra_obj(k++), "application/octet-stream");
        if (r && r->status == 202) {
          upload_ms.push_back((now_s() - t0) * 1e3);
          if (upload_ms.back() >= *std::max_element(upload_ms.begin(), upload_ms.end()))
            upload_worst_at = t0 - t_open0;
        } else {
          ++upload_fail;
        }
      }
      rss_peak = std::max(rss_peak, proc_status(pid, "VmRSS"));
      threads_peak = std::max(threads_peak, proc_status(pid, "Threads"));
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
  });

  const double end = now_s() + seconds;
  std::vector<epoll_event> events(1024);
  char buf[8192];
  while (now_s() < end) {
    const int n = ::epoll_wait(ep, events.data(), static_cast<int>(events.size()), 50);
    for (int e = 0; e < n; ++e) {
      const std::size_t i = events[e].data.u64;
      Conn& c = conns[i];
      if (c.fd < 0) continue;
      bool closed = (events[e].events & (EPOLLHUP | EPOLLERR)) != 0;
      for (;;) {
        const ssize_t r = ::recv(c.fd, buf, sizeof buf, 0);
        if (r > 0) {
          if (c.kind != Conn::sse &&
              std::string_view(buf, static_cast<std::size_t>(r)).find(" 408 ") != std::string_view::npos)
            c.got_408 = true;
          continue;
        }
        if (r == 0 || (errno != EAGAIN && errno != EINTR)) closed = true;
        break;
      }
      if (closed) {
        close_conn(i);
        open_conn(i);  // the pressure stays
      }
    }
    const double t = now_s();
    for (std::size_t i = 0; i < static_cast<std::size_t>(trickle); ++i) {
      Conn& c = conns[i];
      if (c.fd < 0) {
        open_conn(i);
        continue;
      }
      if (t < c.next_send) continue;
      c.next_send = t + 1;  // a byte a second
      const char byte = c.kind == Conn::head ? 'X' : 'b';
      if (::send(c.fd, &byte, 1, MSG_NOSIGNAL) < 0 && errno != EAGAIN) {
        close_conn(i);
        open_conn(i);
      }
    }
  }
  done = true;
  probe.join();
  std::size_t sse_open = 0;
  for (std::size_t i = static_cast<std::size_t>(trickle); i < conns.size(); ++i) sse_open += conns[i].fd >= 0;
  const long rss_end = proc_status(pid, "VmRSS");
  const double cpu_end = proc_cpu_seconds(pid);
  for (std::size_t i = 0; i < conns.size(); ++i) {
    if (conns[i].fd >= 0) ::close(conns[i].fd);
  }
  ::kill(pid, SIGTERM);
  idle.join();
  const double t_stop = now_s();
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0 && now_s() - t_stop < 20)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  if (::waitpid(pid, &status, WNOHANG) == 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
  }

  std::printf("opened %zu connections in %.2f s (%zu connect failures)\n", conns.size(), t_opened,
              connect_failures);
  std::printf("GET /healthz:   %zu answered, %zu failed; p50 %.1f ms, p99 %.1f ms, max %.1f ms\n",
              health_ms.size(), health_fail, percentile(health_ms, 0.5), percentile(health_ms, 0.99),
              percentile(health_ms, 1.0));
  std::printf("small upload:   %zu accepted, %zu failed; p50 %.1f ms, p99 %.1f ms, max %.1f ms\n",
              upload_ms.size(), upload_fail, percentile(upload_ms, 0.5), percentile(upload_ms, 0.99),
              percentile(upload_ms, 1.0));
  std::printf("worst /healthz at %.1f s, worst upload at %.1f s after the connections opened\n",
              health_worst_at, upload_worst_at);
  std::printf("server CPU during the run: %.1f s of %.1f s wall\n", cpu_end - cpu0, seconds);
  std::printf(
      "trickled heads cut by the server: %zu (median life %.1f s); bodies cut: %zu (median life %.1f s, %zu "
      "answered 408)\n",
      cuts_head, percentile(head_lifetimes, 0.5), cuts_body, percentile(body_lifetimes, 0.5), got_408);
  std::printf("SSE streams still open at the end: %zu of %d (%zu ended early)\n", sse_open, sse, sse_lost);
  const double ka = keepalive_closed_after.load();
  if (ka >= 0)
    std::printf("idle keep-alive closed by the server after %.1f s\n", ka);
  else
    std::printf("idle keep-alive not closed by the server within the run\n");
  std::printf(
      "server RSS: %.1f MB before, peak %.1f MB, %.1f MB at the end (growth %.1f MB); threads %ld before, "
      "peak %ld\n",
      rss0 / 1024.0, rss_peak / 1024.0, rss_end / 1024.0, (rss_peak - rss0) / 1024.0, threads0, threads_peak);
  // Where an upload's time went, as the server logged it.
  std::vector<double> read_ms, validate_ms, commit_ms;
  std::istringstream lines(read_bytes(log));
  for (std::string line; std::getline(lines, line);) {
    if (line.find("\"type\":\"upload\"") == std::string::npos) continue;
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_object()) continue;
    read_ms.push_back(j.value("read_ms", 0.0));
    validate_ms.push_back(j.value("validate_ms", 0.0));
    commit_ms.push_back(j.value("commit_ms", 0.0));
  }
  std::printf(
      "upload phases in the server (p50 / max ms): read %.1f / %.1f, validate %.1f / %.1f, commit %.1f / "
      "%.1f\n",
      percentile(read_ms, 0.5), percentile(read_ms, 1), percentile(validate_ms, 0.5),
      percentile(validate_ms, 1), percentile(commit_ms, 0.5), percentile(commit_ms, 1));
  std::error_code ec;
  if (!std::getenv("PDEMESH_BENCH_KEEP")) fs::remove_all(dir, ec);
  return 0;
}
