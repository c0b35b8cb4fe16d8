// Benchmark of pdemesh-server (prints figures; never a test):
//   1. POST-to-202 latency (p50, p99) of a 5 MB GLB with 20 concurrent clients on loopback; the jobs
//      are held by a test hook so that only the upload path (read, store, validate in a child
//      process, commit) is measured.
//   2. Jobs per minute for bunny_hr with 2 workers, and the server's own overhead: the worker
//      process's wall time minus the time inside run_pipeline, as a share of the wall time.
// Usage: bench_server [--jobs N] [--levels L] [--uploads-per-client K]
// The server binary is taken from this executable's folder.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/mesh_io.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr int kClients = 20;
constexpr std::size_t kTargetUploadBytes = 5u << 20;

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// An uncompressed GLB of a wavy grid, sized to about 5 MB (positions + normals + indices).
std::string make_upload() {
  // bytes ~= (n+1)^2 * 24 (position + normal) + 2 n^2 * 12 (indices) = 48 n^2 for large n
  const int n = static_cast<int>(std::sqrt(static_cast<double>(kTargetUploadBytes) / 48.0));
  pdemesh::TriangleMesh m;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const double x = static_cast<double>(i) / n, y = static_cast<double>(j) / n;
      m.positions.push_back({x, y, 0.05 * std::sin(12 * x) * std::cos(9 * y)});
      m.normals.push_back({0, 0, 1});
    }
  }
  auto id = [&](int i, int j) { return static_cast<pdemesh::VertexId>(j * (n + 1) + i); };
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      m.faces.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.faces.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
  pdemesh::WriteOptions wo;
  wo.compression = pdemesh::Compression::none;
  auto glb = pdemesh::write_glb(std::span<const pdemesh::TriangleMesh>(&m, 1), wo);
  if (!glb.ok()) return {};
  return std::string(glb->begin(), glb->end());
}

struct Server {
  pid_t pid = -1;
  int port = 0;
};

Server start_server(const std::string& exe, const fs::path& dir) {
  Server s;
  const std::string log = (dir / "server.log").string();
  std::vector<std::string> args = {exe,
                                   "--listen",
                                   "127.0.0.1:0",
                                   "--data",
                                   (dir / "data").string(),
                                   "--workers",
                                   "2",
                                   "--queue-size",
                                   "1000",
                                   "--max-upload-bytes",
                                   "64M",
                                   "--enable-test-hooks"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  s.pid = ::fork();
  if (s.pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) ::dup2(fd, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  const std::string marker = "pdemesh-server listening on http://127.0.0.1:";
  for (int i = 0; i < 500; ++i) {
    const std::string text = read_bytes(log);
    const auto at = text.find(marker);
    if (at != std::string::npos && text.find('\n', at) != std::string::npos) {
      s.port = std::atoi(text.c_str() + at + marker.size());
      return s;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return s;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(p * v.size())) - 1);
  return v[k];
}

std::string shared_data(const std::string& rel) {
  const char* env = std::getenv("PDEMESH_SHARED_DATA");
  const fs::path p = fs::path(env && *env ? env : PDEMESH_SHARED_DATA_DEFAULT) / rel;
  return fs::exists(p) ? p.string() : std::string();
}

}  // namespace

int main(int argc, char** argv) {
  int jobs = 4, levels = 3, uploads_per_client = 5;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--jobs")
      jobs = std::max(1, std::atoi(argv[i + 1]));
    else if (a == "--levels")
      levels = std::atoi(argv[i + 1]);
    else if (a == "--uploads-per-client")
      uploads_per_client = std::max(1, std::atoi(argv[i + 1]));
  }
  const std::string exe = (fs::read_symlink("/proc/self/exe").parent_path() / "pdemesh-server").string();
  if (!fs::exists(exe)) {
    std::fprintf(stderr, "bench_server: %s is not built (ninja pdemesh-server)\n", exe.c_str());
    return 1;
  }
  std::string tmpl = (fs::temp_directory_path() / "pdemesh-bench-server-XXXXXX").string();
  const fs::path dir = ::mkdtemp(tmpl.data());
  const Server s = start_server(exe, dir);
  if (s.port <= 0) {
    std::fprintf(stderr, "bench_server: the server did not start\n");
    return 1;
  }
  std::printf("pdemesh-server benchmark (pid %d, port %d, 2 workers, %u hardware threads)\n", s.pid, s.port,
              std::thread::hardware_concurrency());

  // ---- 1. upload latency -----------------------------------------------------------------------
  const std::string upload = make_upload();
  {
    // One client alone first: the cost of one upload without contention.
    httplib::Client cli("127.0.0.1", s.port);
    cli.set_read_timeout(60, 0);
    std::vector<double> solo;
    std::vector<std::string> solo_ids;
    for (int k = 0; k < 5; ++k) {
      const double a = now_s();
      auto r = cli.Post("/v1/jobs?levels=1", httplib::Headers{{"X-Pdemesh-Test-Hook", "sleep=600000"}},
                        upload, "model/gltf-binary");
      if (r && r->status == 202) {
        solo.push_back(now_s() - a);
        solo_ids.push_back(json::parse(r->body).value("id", ""));
      }
    }
    std::printf("\n[upload] one client alone, %zu uploads: POST-to-202 p50 %.1f ms, max %.1f ms\n",
                solo.size(), percentile(solo, 0.5) * 1e3, percentile(solo, 1.0) * 1e3);
    for (const auto& id : solo_ids) cli.Delete(("/v1/jobs/" + id).c_str());
    for (const auto& id : solo_ids) cli.Delete(("/v1/jobs/" + id).c_str());
  }
  std::vector<double> latencies;
  std::vector<std::string> ids;
  std::mutex mutex;
  int refused = 0, failed = 0;
  const double t0 = now_s();
  std::vector<std::thread> threads;
  for (int c = 0; c < kClients; ++c) {
    threads.emplace_back([&] {
      httplib::Client cli("127.0.0.1", s.port);
      cli.set_read_timeout(60, 0);
      cli.set_write_timeout(60, 0);
      for (int k = 0; k < uploads_per_client; ++k) {
        const double a = now_s();
        auto r = cli.Post("/v1/jobs?levels=1", httplib::Headers{{"X-Pdemesh-Test-Hook", "sleep=600000"}},
                          upload, "model/gltf-binary");
        const double b = now_s();
        std::lock_guard lock(mutex);
        if (r && r->status == 202) {
          latencies.push_back(b - a);
          ids.push_back(json::parse(r->body).value("id", ""));
        } else if (r && r->status == 503) {
          ++refused;
        } else {
          ++failed;
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  const double wall = now_s() - t0;
  std::printf(
      "[upload] %zu-byte GLB, %d concurrent clients x %d uploads: %zu accepted, %d refused, %d failed\n",
      upload.size(), kClients, uploads_per_client, latencies.size(), refused, failed);
  std::printf(
      "[upload] POST-to-202 latency: p50 %.1f ms, p99 %.1f ms, max %.1f ms; %.1f uploads/s, %.1f MB/s\n",
      percentile(latencies, 0.5) * 1e3, percentile(latencies, 0.99) * 1e3, percentile(latencies, 1.0) * 1e3,
      latencies.size() / wall, latencies.size() * upload.size() / wall / 1e6);
  {
    httplib::Client cli("127.0.0.1", s.port);
    for (const auto& id : ids) cli.Delete(("/v1/jobs/" + id).c_str());
    for (const auto& id : ids)
      cli.Delete(("/v1/jobs/" + id).c_str());  // second call deletes the canceled job
  }

  // ---- 2. throughput and overhead on bunny_hr --------------------------------------------------
  const std::string bunny_path = shared_data("converted/bunny_hr.glb");
  if (bunny_path.empty()) {
    std::printf("\n[jobs] ../shared/data/converted/bunny_hr.glb is absent: throughput not measured\n");
  } else {
    const std::string bunny = read_bytes(bunny_path);
    httplib::Client cli("127.0.0.1", s.port);
    cli.set_read_timeout(60, 0);
    std::vector<std::string> job_ids;
    const double j0 = now_s();
    for (int k = 0; k < jobs; ++k) {
      auto r = cli.Post(("/v1/jobs?levels=" + std::to_string(levels)).c_str(), bunny, "model/gltf-binary");
      if (r && r->status == 202) job_ids.push_back(json::parse(r->body).value("id", ""));
    }
    std::vector<json> done(job_ids.size());
    std::size_t finished = 0;
    while (finished < job_ids.size()) {
      finished = 0;
      for (std::size_t k = 0; k < job_ids.size(); ++k) {
        if (done[k].is_object()) {
          ++finished;
          continue;
        }
        auto r = cli.Get(("/v1/jobs/" + job_ids[k]).c_str());
        if (!r || r->status != 200) continue;
        json j = json::parse(r->body);
        const std::string st = j.value("status", "");
        if (st == "succeeded" || st == "failed" || st == "canceled") {
          done[k] = j;
          ++finished;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    const double makespan = now_s() - j0;
    double run = 0, pipeline = 0;
    int ok = 0;
    for (const json& j : done) {
      if (j.value("status", "") != "succeeded") {
        std::printf("[jobs] job %s %s: %s\n", j.value("id", "").c_str(), j.value("status", "").c_str(),
                    j["error"].dump().c_str());
        continue;
      }
      ++ok;
      run += j["timings"].value("run_seconds", 0.0);
      pipeline += j["timings"].value("pipeline_seconds", 0.0);
    }
    std::printf(
        "\n[jobs] bunny_hr.glb (%zu bytes), levels %d, %d jobs on 2 workers: %d succeeded in %.1f s"
        " -> %.2f jobs/minute\n",
        bunny.size(), levels, jobs, ok, makespan, ok / makespan * 60);
    if (ok > 0) {
      std::printf(
          "[jobs] per job: worker wall %.2f s, inside run_pipeline %.2f s, server overhead %.3f s = %.1f %%"
          " of the job's wall time\n",
          run / ok, pipeline / ok, (run - pipeline) / ok, 100 * (run - pipeline) / run);
    }
  }
  ::kill(s.pid, SIGTERM);
  ::waitpid(s.pid, nullptr, 0);
  std::error_code ec;
  fs::remove_all(dir, ec);
  return 0;
}
