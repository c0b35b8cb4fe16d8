// Integration tests of the cluster mode (--redis): each test starts its own redis-server on a free
// loopback port with a temporary folder (append-only file, fsync always, as the deployment runs
// it), two API nodes and two worker nodes of the real pdemesh-server binary sharing one data
// folder, and drives them over HTTP. Nodes and Redis are killed with SIGKILL to prove that no
// accepted job is lost. Skipped with a message when redis-server is not installed.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/server_support.h"
#include "tests/test_support.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pdemesh::test::ChildProcess;
using pdemesh::test::find_on_path;
using pdemesh::test::free_port;
using pdemesh::test::get_json;
using pdemesh::test::job_id;
using pdemesh::test::make_temp_dir;
using pdemesh::test::now_s;
using pdemesh::test::read_bytes;
using pdemesh::test::ServerProcess;
using pdemesh::test::sleep_s;
using pdemesh::test::Upload;

// Bounds that only keep a broken cluster from hanging the suite (2 loaded cores); never asserted.
constexpr double kJobDeadlineSeconds = 120;
constexpr double kStartDeadlineSeconds = 20;
// Short, so that a killed worker's job is reclaimed quickly.
const std::string kLease = "2";

std::string server_binary() { return ServerProcess::binary(); }

Upload post_model(httplib::Client& c, const std::string& bytes, const std::string& query,
                  const httplib::Headers& headers = {}) {
  return pdemesh::test::post_model(c, bytes, query, "model/gltf-binary", headers);
}

json wait_for(httplib::Client& c, const std::string& id, const std::set<std::string>& states,
              double timeout = kJobDeadlineSeconds) {
  return pdemesh::test::wait_for(c, id, states, timeout);
}

json wait_terminal(httplib::Client& c, const std::string& id) {
  return pdemesh::test::wait_terminal(c, id, kJobDeadlineSeconds);
}

// Every level file of a succeeded job, by file name.
std::map<std::string, std::string> level_files(httplib::Client& c, const std::string& id) {
  std::map<std::string, std::string> out;
  const json m = get_json(c, "/v1/jobs/" + id + "/manifest");
  if (!m.is_object() || !m.contains("levels")) return out;
  for (const json& l : m["levels"]) {
    auto r = c.Get(l["url"].get<std::string>().c_str());
    if (r && r->status == 200) out[l["file"].get<std::string>()] = r->body;
  }
  return out;
}

std::size_t count_of(const std::string& text, const std::string& needle) {
  std::size_t n = 0;
  for (auto at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

// An event stream's text as one thread reads it and another looks at it.
class SharedText {
 public:
  void append(const char* d, std::size_t n) {
    std::lock_guard lock(mutex_);
    text_.append(d, n);
  }
  std::string get() const {
    std::lock_guard lock(mutex_);
    return text_;
  }

 private:
  mutable std::mutex mutex_;
  std::string text_;
};

// The levels of the level_ready events in an SSE text, in order, and the last event id.
std::vector<int> ready_levels(const std::string& sse, std::string* last_id = nullptr) {
  std::vector<int> levels;
  std::stringstream ss(sse);
  std::string line, id, event;
  while (std::getline(ss, line)) {
    if (line.rfind("id: ", 0) == 0) id = line.substr(4);
    if (line.rfind("event: ", 0) == 0) event = line.substr(7);
    if (line.rfind("data: ", 0) == 0 && event == "level_ready") {
      const json d = json::parse(line.substr(6), nullptr, false);
      if (d.is_object()) levels.push_back(d.value("level", -1));
      if (last_id) *last_id = id;
    }
  }
  return levels;
}

class ClusterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    redis_binary_ = find_on_path("redis-server");
    if (redis_binary_.empty())
      GTEST_SKIP()
          << "redis-server is not installed (scripts/setup.sh installs it): skipping the cluster tests";
    if (!fs::exists(server_binary())) GTEST_SKIP() << "pdemesh-server is not built";
    root_ = make_temp_dir("cluster-test");
    ASSERT_FALSE(root_.empty());
    fs::create_directories(root_ / "redis");
    fs::create_directories(root_ / "data");
    redis_port_ = free_port();
    ASSERT_GT(redis_port_, 0);
  }
  void TearDown() override {
    for (auto& n : nodes_) n->stop();
    nodes_.clear();
    if (redis_) redis_->kill9();
    std::error_code ec;
    if (!root_.empty() && !HasFailure()) fs::remove_all(root_, ec);
  }

  // The deployment's durability settings (docs/decisions/scale_out.md): every write is in the
  // append-only file before Redis answers, so a 202 survives kill -9 of Redis itself.
  bool start_redis() {
    redis_ = std::make_unique<ChildProcess>(
        std::vector<std::string>{redis_binary_, "--port", std::to_string(redis_port_), "--bind", "127.0.0.1",
                                 "--dir", (root_ / "redis").string(), "--appendonly", "yes", "--appendfsync",
                                 "always", "--save", "", "--daemonize", "no", "--protected-mode", "no"},
        (root_ / "redis.log").string());
    if (!redis_->start("Ready to accept connections", kStartDeadlineSeconds)) return false;
    return true;
  }

  std::string redis_url() const { return "redis://127.0.0.1:" + std::to_string(redis_port_); }

  std::vector<std::string> node_args(const std::string& role, std::vector<std::string> extra) {
    std::vector<std::string> args = {server_binary(),
                                     "--redis",
                                     redis_url(),
                                     "--role",
                                     role,
                                     "--data",
                                     (root_ / "data").string(),
                                     "--lease-seconds",
                                     kLease,
                                     "--enable-test-hooks"};
    if (role != "worker") {
      args.push_back("--listen");
      args.push_back("127.0.0.1:0");
    }
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }

  // An API node; its port.
  int start_api(std::vector<std::string> extra = {}) {
    const std::string log = (root_ / ("api" + std::to_string(nodes_.size()) + ".log")).string();
    nodes_.push_back(std::make_unique<ChildProcess>(node_args("api", std::move(extra)), log));
    const bool ok =
        nodes_.back()->start("pdemesh-server listening on http://127.0.0.1:", kStartDeadlineSeconds);
    EXPECT_TRUE(ok) << nodes_.back()->log();
    return ok ? std::atoi(nodes_.back()->found().c_str()) : 0;
  }
  ChildProcess& start_worker(std::vector<std::string> extra = {"--workers", "1"}) {
    const std::string log = (root_ / ("worker" + std::to_string(nodes_.size()) + ".log")).string();
    nodes_.push_back(std::make_unique<ChildProcess>(node_args("worker", std::move(extra)), log));
    EXPECT_TRUE(nodes_.back()->start("pdemesh-server worker ready", kStartDeadlineSeconds))
        << nodes_.back()->log();
    return *nodes_.back();
  }

  // Redis, API nodes A and B, worker nodes 1 and 2.
  void start_cluster(std::vector<std::string> api_extra = {}) {
    ASSERT_TRUE(start_redis()) << read_bytes((root_ / "redis.log").string());
    api_a_ = start_api(api_extra);
    api_b_ = start_api(api_extra);
    ASSERT_GT(api_a_, 0);
    ASSERT_GT(api_b_, 0);
    worker_1_ = &start_worker();
    worker_2_ = &start_worker();
  }

  std::unique_ptr<httplib::Client> client(int port) const {
    auto c = std::make_unique<httplib::Client>("127.0.0.1", port);
    c->set_read_timeout(30, 0);
    c->set_write_timeout(30, 0);
    c->set_connection_timeout(5, 0);
    return c;
  }

  // The worker whose log says it started `id` (attempt `attempt`), or nullptr.
  ChildProcess* worker_running(const std::string& id, int attempt = 1) {
    const std::string needle =
        "\"job\":\"" + id +
        "\",\"event\":\"started\",\"status\":\"running\",\"attempts\":" + std::to_string(attempt);
    for (ChildProcess* w : {worker_1_, worker_2_}) {
      if (w && w->log().find(needle) != std::string::npos) return w;
    }
    return nullptr;
  }

  std::string redis_binary_;
  fs::path root_;
  int redis_port_ = 0;
  std::unique_ptr<ChildProcess> redis_;
  std::vector<std::unique_ptr<ChildProcess>> nodes_;
  int api_a_ = 0, api_b_ = 0;
  ChildProcess* worker_1_ = nullptr;
  ChildProcess* worker_2_ = nullptr;
};

TEST_F(ClusterTest, JobSubmittedToOneApiNodeIsFollowedOnTheOtherAndMatchesAnEmbeddedRun) {
  start_cluster();
  auto a = client(api_a_);
  auto b = client(api_b_);
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  const Upload u = post_model(*a, torus, "levels=2");
  ASSERT_EQ(u.status, 202) << u.body.dump();
  const std::string id = job_id(u);
  std::string events;
  std::thread sse([&] {
    httplib::Client c("127.0.0.1", api_b_);
    c.set_read_timeout(60, 0);
    c.Get(("/v1/jobs/" + id + "/events").c_str(), [&](const char* d, std::size_t n) {
      events.append(d, n);
      return true;
    });
  });
  const json done = wait_terminal(*b, id);
  sse.join();
  ASSERT_EQ(done.value("status", ""), "succeeded") << done.dump();
  EXPECT_EQ(done["levels_ready"], 3);
  EXPECT_EQ(ready_levels(events), (std::vector<int>{0, 1, 2})) << events;
  EXPECT_EQ(count_of(events, "event: done"), 1u) << events;
  int status = 0;
  get_json(*a, "/v1/jobs/" + id + "/report", &status);
  EXPECT_EQ(status, 200);
  const auto files_a = level_files(*a, id);
  EXPECT_EQ(files_a.size(), 3u);
  EXPECT_EQ(files_a, level_files(*b, id));
  auto input = b->Get(("/v1/jobs/" + id + "/input").c_str());
  ASSERT_TRUE(input);
  EXPECT_EQ(input->body, torus);

  // Byte-identical to the single-process server on the same input and options.
  const fs::path solo_data = root_ / "solo";
  const std::string solo_log = (root_ / "solo.log").string();
  ChildProcess solo(
      {server_binary(), "--listen", "127.0.0.1:0", "--data", solo_data.string(), "--workers", "1"}, solo_log);
  ASSERT_TRUE(solo.start("pdemesh-server listening on http://127.0.0.1:", kStartDeadlineSeconds))
      << solo.log();
  auto s = client(std::atoi(solo.found().c_str()));
  const Upload su = post_model(*s, torus, "levels=2");
  ASSERT_EQ(su.status, 202);
  ASSERT_EQ(wait_terminal(*s, job_id(su)).value("status", ""), "succeeded");
  EXPECT_EQ(level_files(*s, job_id(su)), files_a);
  solo.stop();

  // /metrics of either node counts the cluster's jobs.
  auto m = b->Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_NE(m->body.find("pdemesh_jobs{status=\"succeeded\"} 1"), std::string::npos) << m->body;

  // Deleted through one node: gone on both, files too.
  auto del = b->Delete(("/v1/jobs/" + id).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 204);
  get_json(*a, "/v1/jobs/" + id, &status);
  EXPECT_EQ(status, 404);
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / id));
}

TEST_F(ClusterTest, CancelOnOneApiNodeStopsTheRunOnAWorkerWithinASecond) {
  start_cluster();
  auto a = client(api_a_);
  auto b = client(api_b_);
  const Upload u = post_model(*a, read_bytes(pdemesh::test::sample_model()), "levels=1",
                              {{"X-Pdemesh-Test-Hook", "sleep=60000"}});
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  ASSERT_EQ(wait_for(*b, id, {"running"}).value("status", ""), "running");
  ChildProcess* w = nullptr;
  for (int i = 0; i < 100 && !w; ++i, sleep_s(0.05)) w = worker_running(id);
  ASSERT_NE(w, nullptr);
  const double t0 = now_s();
  auto del = b->Delete(("/v1/jobs/" + id).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 200);
  EXPECT_EQ(json::parse(del->body, nullptr, false).value("status", ""), "canceled");
  // The worker logs the abandoned attempt once its child has exited.
  const std::string needle = "\"job\":\"" + id + "\",\"event\":\"attempt_abandoned\"";
  double seen = 0;
  while (now_s() - t0 < 10 && seen == 0) {
    if (w->log().find(needle) != std::string::npos) seen = now_s() - t0;
    sleep_s(0.02);
  }
  ASSERT_GT(seen, 0) << w->log();
  std::printf("cancel reached the worker node and its child exited after %.3f s\n", seen);
  EXPECT_LT(seen, 1.0) << "cancel took " << seen << " s to reach the worker";
  EXPECT_EQ(get_json(*a, "/v1/jobs/" + id).value("status", ""), "canceled");
}

TEST_F(ClusterTest, IdempotencyKeysAndTokensHoldAcrossApiNodes) {
  const fs::path tokens = root_ / "tokens.txt";
  { std::ofstream(tokens) << "alpha-token\nbeta-token\n"; }
  start_cluster({"--token-file", tokens.string()});
  auto a = client(api_a_);
  a->set_bearer_token_auth("alpha-token");
  auto b = client(api_b_);
  b->set_bearer_token_auth("alpha-token");
  auto beta = client(api_b_);
  beta->set_bearer_token_auth("beta-token");
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  const httplib::Headers h = {{"Idempotency-Key", "upload-7"}, {"X-Pdemesh-Test-Hook", "sleep=60000"}};
  const Upload first = post_model(*a, torus, "levels=1", h);
  ASSERT_EQ(first.status, 202);
  const Upload again = post_model(*b, torus, "levels=1", h);
  EXPECT_EQ(again.status, 200);
  EXPECT_EQ(job_id(again), job_id(first));
  // The same key of another owner is another job.
  const Upload other_owner = post_model(*beta, torus, "levels=1", h);
  EXPECT_EQ(other_owner.status, 202);
  EXPECT_NE(job_id(other_owner), job_id(first));
  int status = 0;
  get_json(*beta, "/v1/jobs/" + job_id(first), &status);
  EXPECT_EQ(status, 404);
  get_json(*b, "/v1/jobs/" + job_id(first), &status);
  EXPECT_EQ(status, 200);
  a->Delete(("/v1/jobs/" + job_id(first)).c_str());
  beta->Delete(("/v1/jobs/" + job_id(other_owner)).c_str());
}

TEST_F(ClusterTest, FinishedJobsExpireOnceWithTheirFilesWhileTwoApiNodesSweep) {
  start_cluster({"--result-ttl", "1"});
  auto a = client(api_a_);
  auto b = client(api_b_);
  const Upload u = post_model(*a, read_bytes(pdemesh::test::sample_model()), "levels=1");
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  const json done = wait_terminal(*b, id);
  ASSERT_EQ(done.value("status", ""), "succeeded");
  EXPECT_FALSE(done.value("expires_at", "").empty());
  int status = 200;
  const double deadline = now_s() + 20;
  while (now_s() < deadline && status != 404) {
    get_json(*b, "/v1/jobs/" + id, &status);
    if (status != 404) sleep_s(0.1);
  }
  EXPECT_EQ(status, 404);
  get_json(*a, "/v1/jobs/" + id, &status);
  EXPECT_EQ(status, 404);
  for (int i = 0; i < 50 && fs::exists(root_ / "data" / "jobs" / id); ++i) sleep_s(0.1);
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / id));
  // Exactly one of the two sweeping nodes deleted it.
  const std::string expired = "\"job\":\"" + id + "\",\"event\":\"expired\"";
  EXPECT_EQ(count_of(nodes_[0]->log(), expired) + count_of(nodes_[1]->log(), expired), 1u);
  auto m = a->Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_NE(m->body.find("pdemesh_jobs{status=\"succeeded\"} 0"), std::string::npos) << m->body;
}

TEST_F(ClusterTest, WorkerKilledMidJobFinishesOnTheOtherWorker) {
  start_cluster();
  auto a = client(api_a_);
  const Upload u = post_model(*a, read_bytes(pdemesh::test::sample_model()), "levels=2",
                              {{"X-Pdemesh-Test-Hook", "sleep=2500"}});
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  ChildProcess* w = nullptr;
  for (int i = 0; i < 400 && !w; ++i, sleep_s(0.05)) w = worker_running(id);
  ASSERT_NE(w, nullptr);
  w->kill9();  // its child follows it (PR_SET_PDEATHSIG); the entry stays pending in the group
  const json done = wait_terminal(*client(api_b_), id);
  ASSERT_EQ(done.value("status", ""), "succeeded") << done.dump();
  EXPECT_EQ(done.value("attempts", 0), 2);
  ChildProcess* other = w == worker_1_ ? worker_2_ : worker_1_;
  EXPECT_NE(other->log().find("\"event\":\"reclaimed\",\"job\":\"" + id + "\""), std::string::npos)
      << other->log();
  EXPECT_EQ(level_files(*a, id).size(), 3u);
}

TEST_F(ClusterTest, LateDuplicateOfAReclaimedJobNeverReplacesThePublishedResult) {
  start_cluster();
  auto a = client(api_a_);
  const Upload u = post_model(*a, read_bytes(pdemesh::test::sample_model()), "levels=1",
                              {{"X-Pdemesh-Test-Hook", "sleep=4000"}});
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  ChildProcess* w = nullptr;
  for (int i = 0; i < 400 && !w; ++i, sleep_s(0.05)) w = worker_running(id);
  ASSERT_NE(w, nullptr);
  // Frozen (a long pause, a partition): its lease runs out and the other worker takes the job,
  // while its own child runs on and finishes.
  w->signal(SIGSTOP);
  const json done = wait_terminal(*a, id);
  ASSERT_EQ(done.value("status", ""), "succeeded") << done.dump();
  EXPECT_EQ(done.value("attempts", 0), 2);
  const auto published = level_files(*a, id);
  w->signal(SIGCONT);
  const double deadline = now_s() + 20;
  const std::string log_tail = "\"job\":\"" + id + "\",\"event\":\"";
  bool dropped = false;
  while (now_s() < deadline && !dropped) {
    const std::string log = w->log();
    dropped = log.find(log_tail + "attempt_abandoned\"") != std::string::npos ||
              log.find(log_tail + "late_duplicate_dropped\"") != std::string::npos;
    sleep_s(0.05);
  }
  EXPECT_TRUE(dropped) << w->log();
  const json after = get_json(*a, "/v1/jobs/" + id);
  EXPECT_EQ(after.value("attempts", 0), 2);
  EXPECT_EQ(level_files(*a, id), published);
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / id / "attempts" / "1"));
}

TEST_F(ClusterTest, ApiNodeKilledDuringAnEventStreamResumesOnTheOtherWithNoLevelMissing) {
  start_cluster();
  auto b = client(api_b_);
  const Upload u = post_model(*b, read_bytes(pdemesh::test::sample_model()), "levels=3",
                              {{"X-Pdemesh-Test-Hook", "slow_levels=1200"}});
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  SharedText stream;
  std::atomic<bool> ended{false};
  std::thread sse([&] {
    httplib::Client c("127.0.0.1", api_a_);
    c.set_read_timeout(60, 0);
    c.Get(("/v1/jobs/" + id + "/events").c_str(), [&](const char* d, std::size_t n) {
      stream.append(d, n);
      return true;
    });
    ended = true;
  });
  // Node A dies once the viewer has seen the first level (and before the last).
  const double deadline = now_s() + kJobDeadlineSeconds;
  while (now_s() < deadline && count_of(stream.get(), "event: level_ready") == 0 && !ended) sleep_s(0.02);
  nodes_[0]->kill9();
  sse.join();
  const std::string first = stream.get();
  std::string last_id;
  const std::vector<int> seen = ready_levels(first, &last_id);
  ASSERT_FALSE(seen.empty()) << first;
  ASSERT_LT(seen.size(), 4u) << "the job ended before the node was killed: " << first;
  // What an EventSource does by itself: reconnect (here to the other node) with Last-Event-ID.
  std::string second;
  httplib::Client c("127.0.0.1", api_b_);
  c.set_read_timeout(60, 0);
  c.Get(("/v1/jobs/" + id + "/events").c_str(), httplib::Headers{{"Last-Event-ID", last_id}},
        [&](const char* d, std::size_t n) {
          second.append(d, n);
          return true;
        });
  std::vector<int> all = seen;
  for (int l : ready_levels(second)) all.push_back(l);
  EXPECT_EQ(all, (std::vector<int>{0, 1, 2, 3})) << first << "\n----\n" << second;
  EXPECT_EQ(count_of(second, "event: done"), 1u) << second;
}

TEST_F(ClusterTest, RedisRestartLosesNoAcceptedJob) {
  start_cluster();
  auto a = client(api_a_);
  auto b = client(api_b_);
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  std::vector<std::string> ids;
  for (int i = 0; i < 4; ++i) {
    const Upload u = post_model(i % 2 ? *a : *b, torus, "levels=1", {{"X-Pdemesh-Test-Hook", "sleep=1500"}});
    ASSERT_EQ(u.status, 202);
    ids.push_back(job_id(u));
  }
  // A viewer following the last job keeps its stream through the outage.
  SharedText stream;
  std::thread sse([&] {
    httplib::Client c("127.0.0.1", api_a_);
    c.set_read_timeout(60, 0);
    c.Get(("/v1/jobs/" + ids.back() + "/events").c_str(), [&](const char* d, std::size_t n) {
      stream.append(d, n);
      return true;
    });
  });
  for (int i = 0; i < 500 && count_of(stream.get(), "event: status") == 0; ++i) sleep_s(0.01);
  if (count_of(stream.get(), "event: status") == 0) {
    nodes_[0]->kill9();  // ends the reader's request, so that it can be joined
    sse.join();
    FAIL() << "the event stream did not start: " << stream.get();
  }
  redis_->kill9();
  // While Redis is away: not ready, and uploads are refused with a reason and a retry time.
  const double down = now_s() + 10;
  int ready = 200;
  while (now_s() < down && ready == 200) {
    get_json(*a, "/readyz", &ready);
    if (ready == 200) sleep_s(0.1);
  }
  EXPECT_EQ(ready, 503);
  const Upload refused = post_model(*b, torus, "levels=1");
  EXPECT_EQ(refused.status, 503) << refused.body.dump();
  EXPECT_EQ(refused.body.value("code", ""), "store_unavailable");
  EXPECT_FALSE(refused.retry_after.empty());
  int during = 0;
  const json gone = get_json(*a, "/v1/jobs/" + ids[0], &during);
  EXPECT_EQ(during, 503) << gone.dump();  // unknown now, not "no such job"
  sleep_s(1.0);
  ASSERT_TRUE(start_redis()) << read_bytes((root_ / "redis.log").string());
  for (const auto& id : ids) {
    const json done = wait_terminal(*a, id);
    EXPECT_EQ(done.value("status", ""), "succeeded") << id << " " << done.dump();
  }
  sse.join();
  const std::string events = stream.get();
  EXPECT_EQ(count_of(events, "event: done"), 1u) << events;
  EXPECT_EQ(count_of(events, "job_not_found"), 0u) << events;
  int status = 0;
  for (int i = 0; i < 100 && status != 200; ++i, sleep_s(0.1)) get_json(*b, "/readyz", &status);
  EXPECT_EQ(status, 200);
  const Upload later = post_model(*b, torus, "levels=1");
  EXPECT_EQ(later.status, 202);
}

}  // namespace
