// Integration tests of pdemesh-server: the real binary on 127.0.0.1 with an ephemeral port and a
// temporary data folder, driven over HTTP (and through the `pdemesh` CLI client). Worker crashes,
// hangs and slow runs come from the server's test hooks (--enable-test-hooks + the
// X-Pdemesh-Test-Hook header), the only way to make a worker fail on purpose.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <openssl/evp.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/mesh_io.h"
#include "proto/wire.h"
#include "tests/server_support.h"
#include "tests/test_support.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pdemesh::test::child_processes_of;
using pdemesh::test::get_json;
using pdemesh::test::job_id;
using pdemesh::test::make_temp_dir;
using pdemesh::test::now_s;
using pdemesh::test::post_model;
using pdemesh::test::read_bytes;
using pdemesh::test::ServerProcess;
using pdemesh::test::Upload;

// Generous bounds for jobs on a loaded 2-core machine; tests never assert on time, these only
// keep a broken server from hanging the suite.
constexpr double kJobDeadlineSeconds = 120;

std::string sha256_hex(const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(data.data(), data.size(), md, &len, EVP_sha256(), nullptr);
  std::string out;
  static const char* hex = "0123456789abcdef";
  for (unsigned int i = 0; i < len; ++i) {
    out += hex[md[i] >> 4];
    out += hex[md[i] & 15];
  }
  return out;
}

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(ServerProcess::binary())) GTEST_SKIP() << "pdemesh-server is not built";
    root_ = make_temp_dir("server-test");
    ASSERT_FALSE(root_.empty());
  }
  void TearDown() override {
    for (auto& s : servers_) s->stop();
    servers_.clear();
    std::error_code ec;
    if (!root_.empty() && !HasFailure()) fs::remove_all(root_, ec);
  }

  ServerProcess& start_server(std::vector<std::string> extra = {}, const std::string& data = "data") {
    servers_.push_back(std::make_unique<ServerProcess>(root_ / data, root_, std::move(extra)));
    ServerProcess& s = *servers_.back();
    EXPECT_TRUE(s.start()) << s.log();
    return s;
  }

  fs::path root_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
};

json wait_for(httplib::Client& c, const std::string& id, const std::set<std::string>& states,
              double timeout = kJobDeadlineSeconds) {
  return pdemesh::test::wait_for(c, id, states, timeout);
}

json wait_terminal(httplib::Client& c, const std::string& id, double timeout = kJobDeadlineSeconds) {
  return pdemesh::test::wait_terminal(c, id, timeout);
}

// Every level of a succeeded job downloads, reads back with the project's reader, and has the
// counts the manifest states.
void expect_levels_match_manifest(httplib::Client& c, const std::string& id, int levels,
                                  const std::string& content_type = "model/gltf-binary") {
  int status = 0;
  const json m = get_json(c, "/v1/jobs/" + id + "/manifest", &status);
  ASSERT_EQ(status, 200);
  ASSERT_TRUE(m.value("complete", false)) << m.dump();
  ASSERT_EQ(m["levels"].size(), static_cast<std::size_t>(levels + 1));
  for (const json& l : m["levels"]) {
    auto r = c.Get(l["url"].get<std::string>().c_str());
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << l.dump();
    EXPECT_EQ(r->get_header_value("Content-Type"), content_type);
    EXPECT_EQ(r->body.size(), l["bytes"].get<std::size_t>());
    const auto* data = reinterpret_cast<const std::uint8_t*>(r->body.data());
    auto mesh = pdemesh::read_mesh(std::span<const std::uint8_t>(data, r->body.size()));
    ASSERT_TRUE(mesh.ok()) << "level " << l["level"] << ": " << mesh.error().code;
    EXPECT_EQ(mesh->mesh.faces.size(), l["faces"].get<std::size_t>()) << "level " << l["level"];
    EXPECT_EQ(mesh->mesh.positions.size(), l["vertices"].get<std::size_t>()) << "level " << l["level"];
  }
}

// A small valid OBJ (a tetrahedron) whose coordinates depend on `i`, so every upload is distinct.
std::string tetra_obj(int i) {
  const double s = 1.0 + i * 0.125;
  std::ostringstream o;
  o << "v 0 0 0\nv " << s << " 0 0\nv 0 " << s << " 0\nv 0 0 " << s << "\n"
    << "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  return o.str();
}

// Full SSE stream of a job (the server ends it after `done` / `error`).
std::string read_events(int port, const std::string& id) {
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(60, 0);
  std::string body;
  auto r = c.Get(("/v1/jobs/" + id + "/events").c_str(), [&](const char* data, std::size_t n) {
    body.append(data, n);
    return true;
  });
  return body;
}

std::size_t count_of(const std::string& text, const std::string& needle) {
  std::size_t n = 0;
  for (auto at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

void follow_real_model(ServerProcess& s, const std::string& model_path, int levels) {
  auto c = s.client();
  const std::string bytes = read_bytes(model_path);
  ASSERT_FALSE(bytes.empty());
  const Upload u = post_model(*c, bytes, "levels=" + std::to_string(levels));
  ASSERT_EQ(u.status, 202) << u.body.dump();
  const std::string id = job_id(u);
  ASSERT_EQ(id.size(), 32u);
  EXPECT_EQ(u.location, "/v1/jobs/" + id);
  EXPECT_FALSE(u.retry_after.empty());
  EXPECT_EQ(u.body["input"]["sha256"], sha256_hex(bytes));
  EXPECT_EQ(u.body["input"]["bytes"], bytes.size());
  std::string events;
  std::thread sse([&] { events = read_events(s.port(), id); });
  const json done = wait_terminal(*c, id);
  sse.join();
  ASSERT_EQ(done.value("status", ""), "succeeded") << done.dump();
  EXPECT_EQ(done["levels_ready"], levels + 1);
  EXPECT_TRUE(done["manifest"].is_object());
  expect_levels_match_manifest(*c, id, levels);
  EXPECT_EQ(count_of(events, "event: level_ready"), static_cast<std::size_t>(levels + 1)) << events;
  EXPECT_EQ(count_of(events, "event: done"), 1u) << events;
  EXPECT_NE(events.find("\"status\":\"succeeded\""), std::string::npos);
  int status = 0;
  const json report = get_json(*c, "/v1/jobs/" + id + "/report", &status);
  EXPECT_EQ(status, 200);
  EXPECT_TRUE(report.is_object());
}

TEST_F(ServerTest, SampleTorusUploadFollowedToSucceededAndEveryLevelReadsBack) {
  ServerProcess& s = start_server();
  follow_real_model(s, pdemesh::test::sample_model(), 2);
}

TEST_F(ServerTest, BunnyUploadFollowedToSucceededAndEveryLevelReadsBack) {
  PDEMESH_SHARED_OR_SKIP(bunny, "converted/bunny.glb");
  ServerProcess& s = start_server();
  follow_real_model(s, bunny, 2);
}

// quantization=BITS reaches the Draco encoder: the job echoes it, and its levels are bigger than
// at the default 16 bits (finer positions compress less).
TEST_F(ServerTest, QuantizationParameterSetsTheDracoPositionBits) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  std::size_t bytes[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    const Upload u = post_model(*c, torus, k == 0 ? "levels=1" : "levels=1&quantization=24");
    ASSERT_EQ(u.status, 202) << u.body.dump();
    EXPECT_EQ(u.body["options"].value("quantization", 0), k == 0 ? 16 : 24) << u.body.dump();
    const std::string id = job_id(u);
    const json done = wait_terminal(*c, id);
    ASSERT_EQ(done.value("status", ""), "succeeded") << done.dump();
    expect_levels_match_manifest(*c, id, 1);
    int status = 0;
    const json m = get_json(*c, "/v1/jobs/" + id + "/manifest", &status);
    ASSERT_EQ(status, 200);
    bytes[k] = m["levels"][1]["bytes"].get<std::size_t>();
  }
  EXPECT_GT(bytes[1], bytes[0]);
}

// format=obj|ply reaches the encoder: the levels are served with the format's content type, read
// back as the manifest says, and `pdemesh submit --format ply -o` writes level_<k>.ply; a GLB-only
// option with another format and a base below a tetrahedron are refused at submit (400), not after.
TEST_F(ServerTest, FormatParameterServesObjAndPlyLevels) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  for (const std::string format : {"obj", "ply"}) {
    const Upload u = post_model(*c, torus, "levels=1&format=" + format);
    ASSERT_EQ(u.status, 202) << u.body.dump();
    EXPECT_EQ(u.body["options"].value("format", ""), format);
    const std::string id = job_id(u);
    ASSERT_EQ(wait_terminal(*c, id).value("status", ""), "succeeded");
    expect_levels_match_manifest(*c, id, 1, format == "obj" ? "model/obj" : "application/octet-stream");
    const json m = get_json(*c, "/v1/jobs/" + id + "/manifest");
    EXPECT_EQ(m["levels"][1].value("file", ""), "level_1." + format);
  }
  for (const std::string query : {"format=obj&quantization=20", "base_faces=2", "levels=1&levels=2"}) {
    const Upload u = post_model(*c, torus, query);
    EXPECT_EQ(u.status, 400) << query;
    EXPECT_EQ(u.content_type, "application/problem+json") << query;
  }
  const std::string cli = pdemesh::test::binary_dir() + "/pdemesh";
  if (!fs::exists(cli)) return;
  const fs::path out = root_ / "ply";
  const std::string cmd = "PDEMESH_SERVER=" + s.url() + " '" + cli + "' submit '" +
                          pdemesh::test::sample_model() + "' --levels 1 --format ply -o '" + out.string() +
                          "' >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  for (int k = 0; k <= 1; ++k) {
    auto mesh = pdemesh::read_mesh_file((out / ("level_" + std::to_string(k) + ".ply")).string());
    ASSERT_TRUE(mesh.ok()) << k;
  }
}

TEST_F(ServerTest, LevelsAreImmutableWithStrongEtagRangeAnd304) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const Upload u = post_model(*c, read_bytes(pdemesh::test::sample_model()), "levels=1&compression=none");
  ASSERT_EQ(u.status, 202) << u.body.dump();
  const std::string id = job_id(u);
  ASSERT_EQ(wait_terminal(*c, id).value("status", ""), "succeeded");
  const std::string path = "/v1/jobs/" + id + "/levels/1";
  auto full = c->Get(path.c_str());
  ASSERT_TRUE(full);
  ASSERT_EQ(full->status, 200);
  const std::string etag = full->get_header_value("ETag");
  ASSERT_GE(etag.size(), 3u);
  EXPECT_EQ(etag.front(), '"');  // strong: no W/ prefix
  auto again = c->Get(path.c_str(), httplib::Headers{{"If-None-Match", etag}});
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 304);
  EXPECT_TRUE(again->body.empty());
  auto other = c->Get(path.c_str(), httplib::Headers{{"If-None-Match", "\"something-else\""}});
  ASSERT_TRUE(other);
  EXPECT_EQ(other->status, 200);
  auto part = c->Get(path.c_str(), httplib::Headers{{"Range", "bytes=10-109"}});
  ASSERT_TRUE(part);
  EXPECT_EQ(part->status, 206);
  EXPECT_EQ(part->body, full->body.substr(10, 100));
  EXPECT_EQ(part->get_header_value("Content-Range"), "bytes 10-109/" + std::to_string(full->body.size()));
  auto outside = c->Get(path.c_str(),
                        httplib::Headers{{"Range", "bytes=" + std::to_string(full->body.size() + 10) + "-"}});
  ASSERT_TRUE(outside);
  EXPECT_EQ(outside->status, 416);
  auto missing = c->Get(("/v1/jobs/" + id + "/levels/7").c_str());
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  EXPECT_EQ(json::parse(missing->body).value("code", ""), "level_not_found");
}

TEST_F(ServerTest, CliSubmitWaitStatusDownloadCancel) {
  const std::string cli = pdemesh::test::binary_dir() + "/pdemesh";
  if (!fs::exists(cli)) GTEST_SKIP() << "pdemesh CLI is not built";
  ServerProcess& s = start_server();
  const fs::path out = root_ / "out";
  const fs::path ids = root_ / "id.txt";
  auto run = [&](const std::string& args) {
    const std::string cmd = "PDEMESH_SERVER=" + s.url() + " '" + cli + "' " + args + " >'" + ids.string() +
                            "' 2>>'" + (root_ / "cli.log").string() + "'";
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  };
  ASSERT_EQ(run("submit '" + pdemesh::test::sample_model() + "' --levels 2 --wait -o '" + out.string() + "'"),
            0)
      << read_bytes((root_ / "cli.log").string());
  std::string id = read_bytes(ids.string());
  while (!id.empty() && (id.back() == '\n' || id.back() == '\r')) id.pop_back();
  ASSERT_EQ(id.size(), 32u) << id;
  const json manifest = json::parse(read_bytes((out / "manifest.json").string()), nullptr, false);
  ASSERT_TRUE(manifest.is_object());
  ASSERT_EQ(manifest["levels"].size(), 3u);
  for (const json& l : manifest["levels"]) {
    const std::string file = (out / l["file"].get<std::string>()).string();
    auto mesh = pdemesh::read_mesh_file(file);
    ASSERT_TRUE(mesh.ok()) << file;
    EXPECT_EQ(mesh->mesh.faces.size(), l["faces"].get<std::size_t>());
  }
  EXPECT_TRUE(fs::is_regular_file(out / "report.json"));

  EXPECT_EQ(run("status " + id + " --json"), 0);
  EXPECT_EQ(json::parse(read_bytes(ids.string()), nullptr, false).value("status", ""), "succeeded");
  EXPECT_EQ(run("wait " + id), 0);
  const fs::path out2 = root_ / "out2";
  EXPECT_EQ(run("download " + id + " -o '" + out2.string() + "'"), 0);
  for (const json& l : manifest["levels"]) {
    const std::string f = l["file"].get<std::string>();
    EXPECT_EQ(read_bytes((out / f).string()), read_bytes((out2 / f).string())) << f;
  }
  EXPECT_EQ(read_bytes((out / "manifest.json").string()), read_bytes((out2 / "manifest.json").string()));

  // Exit codes: usage 2, network 3, job failed 1, timeout 4.
  EXPECT_EQ(run("status"), 2);
  EXPECT_EQ(run("status not-an-id"), 2);
  EXPECT_EQ(run("status " + id + " --server http://127.0.0.1:1"), 3);
  auto c = s.client();
  const Upload crash = post_model(*c, read_bytes(pdemesh::test::sample_model()), "levels=1",
                                  "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "crash"}});
  ASSERT_EQ(crash.status, 202);
  EXPECT_EQ(run("wait " + job_id(crash)), 1);
  const Upload slow = post_model(*c, read_bytes(pdemesh::test::sample_model()), "levels=1",
                                 "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "sleep=30000"}});
  ASSERT_EQ(slow.status, 202);
  EXPECT_EQ(run("wait " + job_id(slow) + " --timeout 0.5"), 4);
  EXPECT_EQ(run("cancel " + job_id(slow)), 0);
  EXPECT_EQ(wait_terminal(*c, job_id(slow)).value("status", ""), "canceled");
  EXPECT_EQ(run("cancel " + id), 0);  // finished: deleted
  EXPECT_EQ(run("status " + id), 3);  // now 404
}

// Hand-made malformed uploads; the expected code is what the project's reader says about the same
// bytes, and the HTTP status is proto/'s mapping of that error.
std::vector<std::pair<std::string, std::string>> malformed_corpus() {
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  std::vector<std::pair<std::string, std::string>> c;
  c.push_back({"empty", ""});
  std::string random(2048, '\0');
  unsigned state = 12345;
  for (char& ch : random) {
    state = state * 1103515245u + 12345u;
    ch = static_cast<char>(state >> 16);
  }
  c.push_back({"random", random});
  c.push_back({"truncated_header", torus.substr(0, 10)});
  c.push_back({"truncated_half", torus.substr(0, torus.size() / 2)});
  std::string bad_version = torus;
  bad_version[4] = 7;
  c.push_back({"bad_version", bad_version});
  std::string bad_chunk = torus;
  bad_chunk[12] = '\xff';
  bad_chunk[13] = '\xff';
  bad_chunk[14] = '\xff';
  c.push_back({"bad_json_chunk_length", bad_chunk});
  const std::string gltf_head = R"({"asset":{"version":"2.0"},"buffers":[{"byteLength":36,"uri":")";
  const std::string gltf_tail =
      R"("}],"bufferViews":[{"buffer":0,"byteLength":36}],"accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"}],"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"scene":0})";
  c.push_back({"uri_parent", gltf_head + "../../etc/passwd" + gltf_tail});
  c.push_back({"uri_percent", gltf_head + "%2e%2e/%2e%2e/etc/passwd" + gltf_tail});
  c.push_back({"uri_file_scheme", gltf_head + "file:///etc/passwd" + gltf_tail});
  c.push_back({"uri_absolute", gltf_head + "/etc/passwd" + gltf_tail});
  c.push_back({"deep_json", std::string(20000, '[') + std::string(20000, ']')});
  c.push_back({"obj_nan", "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"});
  c.push_back({"obj_index_out_of_range", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"});
  return c;
}

TEST_F(ServerTest, MalformedUploadsGetProblemJsonWithTheReadersCodeAndServerLives) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const pid_t pid = s.pid();
  const json health = get_json(*c, "/healthz");
  ASSERT_EQ(health.value("pid", 0), pid);
  for (const auto& [name, bytes] : malformed_corpus()) {
    const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data());
    auto expected = pdemesh::read_mesh(std::span<const std::uint8_t>(data, bytes.size()));
    ASSERT_FALSE(expected.ok()) << name << " is not malformed for the reader";
    const int expected_status = pdemesh::wire::http_status(expected.error());
    const Upload u = post_model(*c, bytes, "levels=1", "application/octet-stream");
    EXPECT_EQ(u.status, expected_status) << name << ": " << u.body.dump();
    EXPECT_GE(u.status, 400) << name;
    EXPECT_LT(u.status, 500) << name;
    EXPECT_EQ(u.content_type, "application/problem+json") << name;
    ASSERT_TRUE(u.body.is_object()) << name;
    EXPECT_EQ(u.body.value("code", ""), expected.error().code) << name;
    EXPECT_EQ(u.body.value("status", 0), u.status) << name;
    EXPECT_FALSE(u.body.value("detail", "").empty()) << name;
    EXPECT_EQ(u.body.value("type", ""), "urn:pdemesh:problem:" + expected.error().code) << name;
    // Never a path or a library string in what a client sees.
    EXPECT_EQ(u.body.dump().find("/etc/passwd"), std::string::npos) << name;
  }
  EXPECT_TRUE(s.alive());
  EXPECT_EQ(get_json(*c, "/healthz").value("pid", 0), pid);
  // Nothing was accepted, nothing stays in the store.
  std::size_t entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(root_ / "data" / "jobs")) ++entries;
  EXPECT_EQ(entries, 0u);
}

TEST_F(ServerTest, RequestErrorsAreProblemsWithStableCodes) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  struct Case {
    std::string query, type;
    int status;
    std::string code;
  };
  for (const Case& k : {Case{"levels=99", "model/gltf-binary", 400, "invalid_levels"},
                        Case{"levels=two", "model/gltf-binary", 400, "invalid_levels"},
                        Case{"level=2", "model/gltf-binary", 400, "unknown_parameter"},
                        Case{"fit=magic", "model/gltf-binary", 400, "invalid_fit"},
                        Case{"compression=zip", "model/gltf-binary", 400, "invalid_compression"},
                        Case{"quantization=0", "model/gltf-binary", 400, "invalid_quantization"},
                        Case{"quantization=31", "model/gltf-binary", 400, "invalid_quantization"},
                        Case{"levels=1", "text/plain", 415, "unsupported_media_type"}}) {
    const Upload u = post_model(*c, torus, k.query, k.type);
    EXPECT_EQ(u.status, k.status) << k.query;
    EXPECT_EQ(u.body.value("code", ""), k.code) << k.query;
    EXPECT_EQ(u.content_type, "application/problem+json");
  }
  int status = 0;
  EXPECT_EQ(get_json(*c, "/v1/jobs/0123456789abcdef0123456789abcdef", &status).value("code", ""),
            "job_not_found");
  EXPECT_EQ(status, 404);
  EXPECT_EQ(get_json(*c, "/v1/jobs/not-a-job-id", &status).value("code", ""), "job_not_found");
  EXPECT_EQ(status, 404);
  EXPECT_EQ(get_json(*c, "/v2/anything", &status).value("code", ""), "route_not_found");
  EXPECT_EQ(status, 404);
}

TEST_F(ServerTest, OversizeGets413BeforeTheBodyIsReadAndChunkedOrEncodedUploadsAreRefused) {
  ServerProcess& s = start_server({"--max-upload-bytes", "4096"});
  // Raw socket: announce 50 MB, send 1 KB, and the answer must come without the rest.
  const int fd = pdemesh::test::connect_raw(s.port(), 20);
  ASSERT_GE(fd, 0);
  const std::string head =
      "POST /v1/jobs?levels=1 HTTP/1.1\r\nHost: x\r\nContent-Type: model/gltf-binary\r\n"
      "Content-Length: 50000000\r\n\r\n" +
      std::string(1024, 'x');
  ASSERT_EQ(::send(fd, head.data(), head.size(), 0), static_cast<ssize_t>(head.size()));
  const std::string answer = pdemesh::test::read_json_answer(fd);
  ::close(fd);
  ASSERT_EQ(answer.rfind("HTTP/1.1 413", 0), 0u) << answer;
  const json p = json::parse(answer.substr(answer.find("\r\n\r\n") + 4), nullptr, false);
  EXPECT_EQ(p.value("code", ""), "upload_too_large");
  EXPECT_EQ(p.value("limit", 0), 4096);

  auto c = s.client();
  const Upload big = post_model(*c, std::string(5000, 'x'), "levels=1");
  EXPECT_EQ(big.status, 413);
  EXPECT_EQ(big.body.value("code", ""), "upload_too_large");

  httplib::Headers chunked = {{"Transfer-Encoding", "chunked"}};
  auto r = c->Post("/v1/jobs", chunked, std::string("5\r\nhello\r\n0\r\n\r\n"), "model/gltf-binary");
  ASSERT_TRUE(r);
  // cpp-httplib's client adds a Content-Length: both framings at once (chunked alone is in
  // server_abuse_test).
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(json::parse(r->body, nullptr, false).value("code", ""), "ambiguous_body_length");
  auto c2 = s.client();
  const Upload gz = post_model(*c2, "abc", "levels=1", "model/gltf-binary", {{"Content-Encoding", "gzip"}});
  EXPECT_EQ(gz.status, 415);
  EXPECT_EQ(gz.body.value("code", ""), "content_encoding_unsupported");
  EXPECT_TRUE(s.alive());
}

TEST_F(ServerTest, FullQueueAnswers503WithRetryAfterAndCancelWorksQueuedAndRunning) {
  ServerProcess& s = start_server({"--workers", "1", "--queue-size", "2"});
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  const httplib::Headers slow = {{"X-Pdemesh-Test-Hook", "sleep=60000"}};
  const Upload a = post_model(*c, torus, "levels=1", "model/gltf-binary", slow);
  ASSERT_EQ(a.status, 202);
  ASSERT_EQ(wait_for(*c, job_id(a), {"running"}).value("status", ""), "running");
  const Upload b = post_model(*c, torus, "levels=1", "model/gltf-binary", slow);
  const Upload q = post_model(*c, torus, "levels=1", "model/gltf-binary", slow);
  ASSERT_EQ(b.status, 202);
  ASSERT_EQ(q.status, 202);
  const Upload full = post_model(*c, torus, "levels=1", "model/gltf-binary", slow);
  EXPECT_EQ(full.status, 503);
  EXPECT_EQ(full.body.value("code", ""), "queue_full");
  EXPECT_GE(std::atoi(full.retry_after.c_str()), 1);
  EXPECT_EQ(full.body.value("retry_after", 0), std::atoi(full.retry_after.c_str()));
  int status = 0;
  get_json(*c, "/readyz", &status);
  EXPECT_EQ(status, 503);

  // Cancel while queued: frees a queue slot at once.
  auto del = c->Delete(("/v1/jobs/" + job_id(b)).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 200);
  EXPECT_EQ(json::parse(del->body).value("status", ""), "canceled");
  const json bj = get_json(*c, "/v1/jobs/" + job_id(b));
  EXPECT_EQ(bj.value("status", ""), "canceled");
  EXPECT_EQ(bj["error"].value("code", ""), "job_canceled");
  const Upload e = post_model(*c, torus, "levels=1", "model/gltf-binary", slow);
  EXPECT_EQ(e.status, 202);

  // Cancel while running: the worker process is stopped and the next job starts.
  del = c->Delete(("/v1/jobs/" + job_id(a)).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 200);
  EXPECT_EQ(wait_for(*c, job_id(q), {"running"}, 30).value("status", ""), "running");
  const json aj = get_json(*c, "/v1/jobs/" + job_id(a));
  EXPECT_EQ(aj.value("status", ""), "canceled");
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / job_id(a) / "partial"));
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / job_id(a) / "result"));
  // Deleting a finished (canceled) job removes it.
  del = c->Delete(("/v1/jobs/" + job_id(a)).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 204);
  get_json(*c, "/v1/jobs/" + job_id(a), &status);
  EXPECT_EQ(status, 404);
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / job_id(a)));
  c->Delete(("/v1/jobs/" + job_id(q)).c_str());
  c->Delete(("/v1/jobs/" + job_id(e)).c_str());
}

TEST_F(ServerTest, CrashingOrHangingWorkerFailsTheJobWithAReasonAndServerLivesOn) {
  ServerProcess& s = start_server({"--job-timeout", "2"});
  auto c = s.client();
  const pid_t pid = s.pid();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  const Upload crash =
      post_model(*c, torus, "levels=1", "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "crash"}});
  const Upload hang =
      post_model(*c, torus, "levels=1", "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "hang"}});
  ASSERT_EQ(crash.status, 202);
  ASSERT_EQ(hang.status, 202);
  const json cj = wait_terminal(*c, job_id(crash));
  EXPECT_EQ(cj.value("status", ""), "failed");
  EXPECT_EQ(cj["error"].value("code", ""), "worker_crashed");
  EXPECT_NE(cj["error"].value("detail", "").find("SIGABRT"), std::string::npos) << cj.dump();
  const json hj = wait_terminal(*c, job_id(hang));
  EXPECT_EQ(hj.value("status", ""), "failed");
  EXPECT_EQ(hj["error"].value("code", ""), "job_timeout");
  // A decoder crash during validation refuses the upload instead.
  const Upload vcrash =
      post_model(*c, torus, "levels=1", "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "validate_crash"}});
  EXPECT_EQ(vcrash.status, 422);
  EXPECT_EQ(vcrash.body.value("code", ""), "model_reader_crashed");
  EXPECT_TRUE(s.alive());
  EXPECT_EQ(get_json(*c, "/healthz").value("pid", 0), pid);
  const std::string metrics = c->Get("/metrics")->body;
  EXPECT_NE(metrics.find("pdemesh_jobs{status=\"failed\"} 2"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("pdemesh_worker_timeouts_total 1"), std::string::npos) << metrics;
}

// kill -9 with one job running and two queued, restart on the same folder: every job ends
// succeeded or failed with a reason, and no partial result is left behind.
TEST_F(ServerTest, KillNineWithJobsRunningAndQueuedThenRestartFinishesEveryJob) {
  ServerProcess& s = start_server({"--workers", "1"});
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  const Upload a =
      post_model(*c, torus, "levels=1", "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "sleep=1500"}});
  const Upload b = post_model(*c, torus, "levels=1");
  const Upload q = post_model(*c, torus, "levels=1");
  ASSERT_EQ(a.status, 202);
  ASSERT_EQ(b.status, 202);
  ASSERT_EQ(q.status, 202);
  ASSERT_EQ(wait_for(*c, job_id(a), {"running"}).value("status", ""), "running");
  s.kill9();
  // The worker dies with the server (PR_SET_PDEATHSIG): nobody writes into the store any more.
  const double deadline = now_s() + 5;
  while (child_processes_of(root_ / "data") && now_s() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_FALSE(child_processes_of(root_ / "data"));

  ASSERT_TRUE(s.start()) << s.log();
  auto c2 = s.client();
  for (const Upload* u : {&a, &b, &q}) {
    const json j = wait_terminal(*c2, job_id(*u));
    const std::string st = j.value("status", "");
    ASSERT_TRUE(st == "succeeded" || st == "failed") << j.dump();
    if (st == "failed") {
      EXPECT_FALSE(j["error"].value("code", "").empty());
      EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / job_id(*u) / "result"));
    } else {
      expect_levels_match_manifest(*c2, job_id(*u), 1);
    }
  }
  // The interrupted job was run again.
  const json aj = get_json(*c2, "/v1/jobs/" + job_id(a));
  EXPECT_EQ(aj.value("attempts", 0), 2);
  for (const auto& e : fs::recursive_directory_iterator(root_ / "data")) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(name != "partial" && name != "result.tmp" && name.find(".tmp") == std::string::npos)
        << e.path();
  }
}

TEST_F(ServerTest, KillNineAfterTheLastAttemptFailsTheJobWithAReason) {
  ServerProcess& s = start_server({"--workers", "1", "--max-attempts", "1"});
  auto c = s.client();
  const Upload a = post_model(*c, read_bytes(pdemesh::test::sample_model()), "levels=1", "model/gltf-binary",
                              {{"X-Pdemesh-Test-Hook", "sleep=60000"}});
  ASSERT_EQ(a.status, 202);
  ASSERT_EQ(wait_for(*c, job_id(a), {"running"}).value("status", ""), "running");
  s.kill9();
  ASSERT_TRUE(s.start()) << s.log();
  auto c2 = s.client();
  const json j = get_json(*c2, "/v1/jobs/" + job_id(a));
  EXPECT_EQ(j.value("status", ""), "failed");
  EXPECT_EQ(j["error"].value("code", ""), "job_interrupted");
  EXPECT_FALSE(j["error"].value("detail", "").empty());
}

TEST_F(ServerTest, SigtermEndsEventStreamsRequeuesTheRunningJobAndExits) {
  ServerProcess& s = start_server({"--workers", "1"});
  auto c = s.client();
  const Upload a = post_model(*c, tetra_obj(5), "levels=1", "application/octet-stream",
                              {{"X-Pdemesh-Test-Hook", "sleep=60000"}});
  ASSERT_EQ(a.status, 202);
  ASSERT_EQ(wait_for(*c, job_id(a), {"running"}).value("status", ""), "running");
  std::atomic<bool> stream_ended{false};
  std::thread sse([&] {
    read_events(s.port(), job_id(a));
    stream_ended = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(s.terminate(20), 0);
  sse.join();
  EXPECT_TRUE(stream_ended);
  ASSERT_TRUE(s.start()) << s.log();
  auto c2 = s.client();
  const json j = get_json(*c2, "/v1/jobs/" + job_id(a));
  const std::string st = j.value("status", "");
  EXPECT_TRUE(st == "queued" || st == "running") << j.dump();
  EXPECT_LE(j.value("attempts", 0), 1);  // an orderly stop does not use up an attempt
  c2->Delete(("/v1/jobs/" + job_id(a)).c_str());
}

// An OBJ padded with comment lines to `bytes`: read and validated like a model of that size.
std::string padded_obj(int i, std::size_t bytes) {
  std::string s = tetra_obj(i);
  const std::string line = "# padding ........................................................\n";
  while (s.size() + line.size() <= bytes) s += line;
  return s;
}

TEST_F(ServerTest, LargeUploadBeyondTheActiveLimitGets503ServerBusyAtOnceAndSmallOnesPass) {
  ServerProcess& s = start_server({"--max-active-uploads", "1"});
  // The first large upload sends half of its body at once and waits: it counts (young, and fast).
  const std::string first = padded_obj(1, 1 << 20);
  const int fd = pdemesh::test::connect_raw(s.port(), 20);
  ASSERT_GE(fd, 0);
  const std::string head =
      "POST /v1/jobs?levels=1 HTTP/1.1\r\nHost: x\r\nContent-Type: application/octet-stream\r\n"
      "Content-Length: " +
      std::to_string(first.size()) + "\r\n\r\n";
  const std::string part = head + first.substr(0, first.size() / 2);
  ASSERT_EQ(::send(fd, part.data(), part.size(), MSG_NOSIGNAL), static_cast<ssize_t>(part.size()));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));

  auto c = s.client();
  const Upload busy = post_model(*c, padded_obj(2, 300 * 1024), "levels=1", "application/octet-stream");
  EXPECT_EQ(busy.status, 503) << busy.body.dump() << busy.transport_error;
  EXPECT_EQ(busy.body.value("code", ""), "server_busy");
  EXPECT_GE(std::atoi(busy.retry_after.c_str()), 1);
  auto c2 = s.client();
  const Upload small = post_model(*c2, tetra_obj(3), "levels=1", "application/octet-stream");
  EXPECT_EQ(small.status, 202) << small.body.dump();

  const std::string rest = first.substr(first.size() / 2);
  ASSERT_EQ(::send(fd, rest.data(), rest.size(), MSG_NOSIGNAL), static_cast<ssize_t>(rest.size()));
  const std::string answer = pdemesh::test::read_json_answer(fd);
  ::close(fd);
  EXPECT_EQ(answer.rfind("HTTP/1.1 202", 0), 0u) << answer;
  // Once it is answered the gate is open again.
  auto c3 = s.client();
  const Upload after = post_model(*c3, padded_obj(4, 300 * 1024), "levels=1", "application/octet-stream");
  EXPECT_EQ(after.status, 202) << after.body.dump();
}

TEST_F(ServerTest, TwentyConcurrentUploadsAreAllAcceptedOrRefusedAndNoneIsLostOrCorrupted) {
  constexpr int kClients = 20;
  ServerProcess& s = start_server({"--workers", "1", "--queue-size", "8"});
  std::vector<Upload> results(kClients);
  std::vector<std::string> bodies(kClients);
  std::vector<std::thread> threads;
  for (int i = 0; i < kClients; ++i) bodies[i] = tetra_obj(i);
  for (int i = 0; i < kClients; ++i) {
    threads.emplace_back([&, i] {
      auto c = s.client();
      results[i] = post_model(*c, bodies[i], "levels=1", "application/octet-stream",
                              {{"X-Pdemesh-Test-Hook", "sleep=60000"}});
    });
  }
  for (auto& t : threads) t.join();
  auto c = s.client();
  std::set<std::string> ids;
  int accepted = 0, refused = 0;
  for (int i = 0; i < kClients; ++i) {
    const Upload& u = results[i];
    if (u.status == 202) {
      ++accepted;
      const std::string id = job_id(u);
      EXPECT_TRUE(ids.insert(id).second) << "duplicate id " << id;
      const json j = get_json(*c, "/v1/jobs/" + id);
      EXPECT_EQ(j["input"].value("sha256", ""), sha256_hex(bodies[i])) << "upload " << i;
      EXPECT_EQ(j["input"].value("faces", 0), 4);
      EXPECT_EQ(read_bytes((root_ / "data" / "jobs" / id / "input").string()), bodies[i]);
    } else {
      EXPECT_EQ(u.status, 503) << "upload " << i << ": " << u.body.dump() << u.transport_error;
      EXPECT_EQ(u.body.value("code", ""), "queue_full");
      EXPECT_FALSE(u.retry_after.empty());
      ++refused;
    }
  }
  EXPECT_EQ(accepted + refused, kClients);
  EXPECT_GE(accepted, 8);  // the queue holds 8, the worker takes one more
  EXPECT_LE(accepted, 9);
  const std::string metrics = c->Get("/metrics")->body;
  EXPECT_NE(metrics.find("pdemesh_jobs_created_total " + std::to_string(accepted)), std::string::npos)
      << metrics;
  for (const auto& id : ids) c->Delete(("/v1/jobs/" + id).c_str());
}

TEST_F(ServerTest, IdempotencyKeyReplaysTheJobAndRefusesADifferentUpload) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const httplib::Headers h = {{"Idempotency-Key", "upload-42"}, {"X-Pdemesh-Test-Hook", "sleep=60000"}};
  const Upload first = post_model(*c, tetra_obj(1), "levels=1", "application/octet-stream", h);
  ASSERT_EQ(first.status, 202);
  const Upload again = post_model(*c, tetra_obj(1), "levels=1", "application/octet-stream", h);
  EXPECT_EQ(again.status, 200);
  EXPECT_EQ(job_id(again), job_id(first));
  const Upload other = post_model(*c, tetra_obj(2), "levels=1", "application/octet-stream", h);
  EXPECT_EQ(other.status, 422);
  EXPECT_EQ(other.body.value("code", ""), "idempotency_key_reused");
  c->Delete(("/v1/jobs/" + job_id(first)).c_str());
}

TEST_F(ServerTest, BearerTokensIsolateJobsAndCorsFollowsTheAllowlist) {
  const fs::path tokens = root_ / "tokens.txt";
  std::ofstream(tokens) << "# two users\nalpha-token\nbeta-token\n";
  ServerProcess& s =
      start_server({"--token-file", tokens.string(), "--cors-origin", "http://viewer.example"});
  auto anon = s.client();
  const Upload refused = post_model(*anon, tetra_obj(0), "levels=1", "application/octet-stream");
  EXPECT_EQ(refused.status, 401);
  EXPECT_EQ(refused.body.value("code", ""), "unauthorized");
  auto alpha = s.client();
  alpha->set_bearer_token_auth("alpha-token");
  auto beta = s.client();
  beta->set_bearer_token_auth("beta-token");
  const Upload mine = post_model(*alpha, tetra_obj(0), "levels=1", "application/octet-stream",
                                 {{"X-Pdemesh-Test-Hook", "sleep=60000"}});
  ASSERT_EQ(mine.status, 202);
  int status = 0;
  get_json(*alpha, "/v1/jobs/" + job_id(mine), &status);
  EXPECT_EQ(status, 200);
  const json theirs = get_json(*beta, "/v1/jobs/" + job_id(mine), &status);
  EXPECT_EQ(status, 404);
  EXPECT_EQ(theirs.value("code", ""), "job_not_found");
  auto del = beta->Delete(("/v1/jobs/" + job_id(mine)).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 404);
  get_json(*anon, "/v1/jobs/" + job_id(mine), &status);
  EXPECT_EQ(status, 401);

  auto ok = anon->Get("/healthz", httplib::Headers{{"Origin", "http://viewer.example"}});
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(ok->get_header_value("Access-Control-Allow-Origin"), "http://viewer.example");
  auto other = anon->Get("/healthz", httplib::Headers{{"Origin", "http://evil.example"}});
  ASSERT_TRUE(other);
  EXPECT_FALSE(other->has_header("Access-Control-Allow-Origin"));
  auto pre = anon->Options("/v1/jobs", httplib::Headers{{"Origin", "http://viewer.example"},
                                                        {"Access-Control-Request-Method", "POST"}});
  ASSERT_TRUE(pre);
  EXPECT_EQ(pre->status, 204);
  EXPECT_NE(pre->get_header_value("Access-Control-Allow-Methods").find("POST"), std::string::npos);
  alpha->Delete(("/v1/jobs/" + job_id(mine)).c_str());
}

TEST_F(ServerTest, FinishedJobsExpireAfterTheConfiguredTime) {
  ServerProcess& s = start_server({"--result-ttl", "1"});
  auto c = s.client();
  const Upload u = post_model(*c, tetra_obj(3), "levels=1", "application/octet-stream",
                              {{"X-Pdemesh-Test-Hook", "crash"}});
  ASSERT_EQ(u.status, 202);
  const json j = wait_terminal(*c, job_id(u));
  ASSERT_EQ(j.value("status", ""), "failed");
  EXPECT_TRUE(j["expires_at"].is_string());
  int status = 200;
  const double deadline = now_s() + 10;
  while (status == 200 && now_s() < deadline) {
    get_json(*c, "/v1/jobs/" + job_id(u), &status);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(status, 404);
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / job_id(u)));
}

// ---- textures and the kept upload (issue 16) ------------------------------------------------------
//
// The worker's "fake_texture" hook announces, stores and keeps one small PNG as a baking run would
// (core/pipeline.h on_textures_ready, then PipelineResult::textures), so these tests hold whatever
// the pipeline bakes; a real textured upload is followed in TexturedUploadServesItsBakedTextures.

std::string fetch(httplib::Client& c, const std::string& path, int* status, std::string* type = nullptr,
                  httplib::Headers headers = {}) {
  auto r = c.Get(path.c_str(), headers);
  *status = r ? r->status : 0;
  if (type) *type = r ? r->get_header_value("Content-Type") : "";
  return r ? r->body : "";
}

TEST_F(ServerTest, TexturesAreServedBesideTheLevelsListedInTheManifestAndKeptOverARestart) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const Upload u = post_model(*c, read_bytes(pdemesh::test::sample_model()), "levels=1", "model/gltf-binary",
                              {{"X-Pdemesh-Test-Hook", "fake_texture"}});
  ASSERT_EQ(u.status, 202) << u.body.dump();
  const std::string id = job_id(u);
  const json done = wait_terminal(*c, id);
  ASSERT_EQ(done.value("status", ""), "succeeded") << done.dump();
  int status = 0;
  const json m = get_json(*c, "/v1/jobs/" + id + "/manifest", &status);
  ASSERT_EQ(status, 200);
  ASSERT_EQ(m["textures"].size(), 1u) << m.dump();
  const json& t = m["textures"][0];
  EXPECT_EQ(t["file"], "texture_base_color.png");
  EXPECT_EQ(t["media_type"], "image/png");
  EXPECT_EQ(t["role"], "base_color");
  // The URL a level's relative URI resolves to: /v1/jobs/<id>/levels/<file>.
  EXPECT_EQ(t["url"], "/v1/jobs/" + id + "/levels/texture_base_color.png");
  EXPECT_EQ(done["manifest"]["textures"], m["textures"]) << "the job document embeds the same list";
  EXPECT_EQ(done["links"]["input"], "/v1/jobs/" + id + "/input");

  std::string type;
  const std::string png = fetch(*c, t["url"], &status, &type);
  ASSERT_EQ(status, 200);
  EXPECT_EQ(type, "image/png");
  EXPECT_EQ(png.size(), t["bytes"].get<std::size_t>());
  EXPECT_EQ(png.substr(1, 3), "PNG");
  EXPECT_EQ(png, read_bytes((root_ / "data" / "jobs" / id / "result" / "texture_base_color.png").string()));
  auto r = c->Get(t["url"].get<std::string>().c_str());
  ASSERT_TRUE(r);
  const std::string etag = r->get_header_value("ETag");
  EXPECT_EQ(etag.front(), '"');
  EXPECT_NE(r->get_header_value("Cache-Control").find("immutable"), std::string::npos);
  fetch(*c, t["url"], &status, nullptr, {{"If-None-Match", etag}});
  EXPECT_EQ(status, 304);
  // A level by its file name is the level by its number.
  const std::string by_number = fetch(*c, "/v1/jobs/" + id + "/levels/1", &status);
  ASSERT_EQ(status, 200);
  EXPECT_EQ(fetch(*c, "/v1/jobs/" + id + "/levels/level_1.glb", &status), by_number);
  EXPECT_EQ(status, 200);
  // The worker announced the texture before the first level, and the store keeps the list.
  const json state =
      json::parse(read_bytes((root_ / "data" / "jobs" / id / "state.json").string()), nullptr, false);
  ASSERT_EQ(state["textures"].size(), 1u);

  // A restart reloads the finished job with its textures.
  s.stop();
  ASSERT_TRUE(s.start()) << s.log();
  auto c2 = s.client();
  EXPECT_EQ(fetch(*c2, t["url"], &status, &type), png);
  EXPECT_EQ(status, 200);
  EXPECT_EQ(get_json(*c2, "/v1/jobs/" + id + "/manifest")["textures"], m["textures"]);

  // Deleting the job removes its textures and its upload with it.
  auto del = c2->Delete(("/v1/jobs/" + id).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 204);
  fetch(*c2, t["url"], &status);
  EXPECT_EQ(status, 404);
  fetch(*c2, "/v1/jobs/" + id + "/input", &status);
  EXPECT_EQ(status, 404);
  EXPECT_FALSE(fs::exists(root_ / "data" / "jobs" / id));
}

TEST_F(ServerTest, TexturesAreServedWhileTheJobRunsAndGoWithACancel) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const Upload u = post_model(*c, read_bytes(pdemesh::test::sample_model()), "levels=1", "model/gltf-binary",
                              {{"X-Pdemesh-Test-Hook", "fake_texture,sleep=30000"}});
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  json m;
  const double deadline = now_s() + kJobDeadlineSeconds;
  while (now_s() < deadline) {
    m = get_json(*c, "/v1/jobs/" + id + "/manifest");
    if (m.is_object() && !m["textures"].empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_EQ(m["textures"].size(), 1u) << m.dump();
  EXPECT_FALSE(m.value("complete", true));
  EXPECT_TRUE(m["levels"].empty()) << "textures come before the first level";
  int status = 0;
  std::string type;
  const std::string png = fetch(*c, m["textures"][0]["url"], &status, &type);
  EXPECT_EQ(status, 200);
  EXPECT_EQ(type, "image/png");
  EXPECT_EQ(png.size(), m["textures"][0]["bytes"].get<std::size_t>());
  auto del = c->Delete(("/v1/jobs/" + id).c_str());
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 200);
  EXPECT_EQ(wait_terminal(*c, id).value("status", ""), "canceled");
  fetch(*c, m["textures"][0]["url"], &status);
  EXPECT_EQ(status, 404);
}

TEST_F(ServerTest, UnknownTextureNamesAndPathTraversalAre404ProblemsNeverAFile) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  const Upload u =
      post_model(*c, torus, "levels=1", "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "fake_texture"}});
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  ASSERT_EQ(wait_terminal(*c, id).value("status", ""), "succeeded");
  const std::string base = "/v1/jobs/" + id + "/levels/";
  const std::string state = read_bytes((root_ / "data" / "jobs" / id / "state.json").string());
  const std::string job_spec = read_bytes((root_ / "data" / "jobs" / id / "job.json").string());
  // name -> code (empty: any 404 problem; the path does not even reach the route)
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"texture_orm.png", "texture_not_found"},         // a texture name the job does not have
      {"texture_base_color.jpg", "texture_not_found"},  // the right role, the wrong type
      {"texture_Base_color.png", "level_not_found"},
      {"%2e%2e", "level_not_found"},
      {"..", ""},
      {"..%2Fstate.json", ""},
      {"..%2f..%2f..%2fjobs%2f" + id + "%2fjob.json", ""},
      {"%2e%2e%2fstate.json", ""},
      {"../state.json", ""},
      {"../../" + id + "/job.json", ""},
      {"state.json", "level_not_found"},
      {"input", "level_not_found"},
      {"manifest.json", "level_not_found"},
      {"report.json", "level_not_found"},
      {"texture_base_color.png%00", "level_not_found"},
      {"texture_base_color.png%2F", ""},
      {"level_9.glb", "level_not_found"},
      {"level_1.obj", "level_not_found"},
      {"-1", "level_not_found"},
      {"999", "level_not_found"},
  };
  for (const auto& [name, code] : cases) {
    auto r = c->Get((base + name).c_str());
    ASSERT_TRUE(r) << name;
    EXPECT_EQ(r->status, 404) << name;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json") << name;
    EXPECT_NE(r->body, state) << name;
    EXPECT_NE(r->body, job_spec) << name;
    EXPECT_NE(r->body, torus) << name;
    const json p = json::parse(r->body, nullptr, false);
    ASSERT_TRUE(p.is_object()) << name << ": " << r->body;
    if (!code.empty()) {
      EXPECT_EQ(p.value("code", ""), code) << name;
    }
  }
  // Another job's texture is not this job's.
  const Upload plain = post_model(*c, torus, "levels=1");
  ASSERT_EQ(plain.status, 202);
  ASSERT_EQ(wait_terminal(*c, job_id(plain)).value("status", ""), "succeeded");
  int status = 0;
  const json p = json::parse(
      fetch(*c, "/v1/jobs/" + job_id(plain) + "/levels/texture_base_color.png", &status), nullptr, false);
  EXPECT_EQ(status, 404);
  EXPECT_EQ(p.value("code", ""), "texture_not_found");
  EXPECT_EQ(get_json(*c, "/v1/jobs/" + job_id(plain) + "/manifest")["textures"], json::array());
}

TEST_F(ServerTest, TheUploadIsKeptAndServedWithItsMediaType) {
  ServerProcess& s = start_server();
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  const std::string obj = tetra_obj(5);
  const Upload g =
      post_model(*c, torus, "levels=1", "model/gltf-binary", {{"X-Pdemesh-Test-Hook", "sleep=30000"}});
  const Upload o = post_model(*c, obj, "levels=1", "application/octet-stream");
  ASSERT_EQ(g.status, 202);
  ASSERT_EQ(o.status, 202);
  int status = 0;
  std::string type;
  // Queued or running: the upload is there from the start.
  EXPECT_EQ(fetch(*c, "/v1/jobs/" + job_id(g) + "/input", &status, &type), torus);
  EXPECT_EQ(status, 200);
  EXPECT_EQ(type, "model/gltf-binary");
  auto part = c->Get(("/v1/jobs/" + job_id(g) + "/input").c_str(), httplib::Headers{{"Range", "bytes=0-3"}});
  ASSERT_TRUE(part);
  EXPECT_EQ(part->status, 206);
  EXPECT_EQ(part->body, "glTF");
  auto r = c->Get(("/v1/jobs/" + job_id(g) + "/input").c_str());
  ASSERT_TRUE(r);
  fetch(*c, "/v1/jobs/" + job_id(g) + "/input", &status, nullptr,
        {{"If-None-Match", r->get_header_value("ETag")}});
  EXPECT_EQ(status, 304);
  c->Delete(("/v1/jobs/" + job_id(g)).c_str());
  // Uploaded as application/octet-stream, served as what the reader found it to be.
  EXPECT_EQ(wait_terminal(*c, job_id(o)).value("status", ""), "succeeded");
  EXPECT_EQ(fetch(*c, "/v1/jobs/" + job_id(o) + "/input", &status, &type), obj);
  EXPECT_EQ(status, 200);
  EXPECT_EQ(type, "model/obj");
  fetch(*c, "/v1/jobs/0123456789abcdef0123456789abcdef/input", &status, &type);
  EXPECT_EQ(status, 404);
  EXPECT_EQ(type, "application/problem+json");
}

TEST_F(ServerTest, CliDownloadFetchesTheTextures) {
  const std::string cli = pdemesh::test::binary_dir() + "/pdemesh";
  if (!fs::exists(cli)) GTEST_SKIP() << "pdemesh CLI is not built";
  ServerProcess& s = start_server();
  auto c = s.client();
  const Upload u = post_model(*c, read_bytes(pdemesh::test::sample_model()), "levels=1", "model/gltf-binary",
                              {{"X-Pdemesh-Test-Hook", "fake_texture"}});
  ASSERT_EQ(u.status, 202);
  const std::string id = job_id(u);
  ASSERT_EQ(wait_terminal(*c, id).value("status", ""), "succeeded");
  const fs::path out = root_ / "out";
  const std::string cmd = "PDEMESH_SERVER=" + s.url() + " '" + cli + "' download " + id + " -o '" +
                          out.string() + "' 2>'" + (root_ / "cli.log").string() + "'";
  const int rc = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << read_bytes((root_ / "cli.log").string());
  EXPECT_EQ(read_bytes((out / "texture_base_color.png").string()),
            read_bytes((root_ / "data" / "jobs" / id / "result" / "texture_base_color.png").string()));
  // OUTDIR is the job's result folder, file for file.
  EXPECT_EQ(read_bytes((out / "manifest.json").string()),
            read_bytes((root_ / "data" / "jobs" / id / "result" / "manifest.json").string()));
  std::set<std::string> files, stored;
  for (const auto& e : fs::directory_iterator(out)) files.insert(e.path().filename().string());
  for (const auto& e : fs::directory_iterator(root_ / "data" / "jobs" / id / "result"))
    stored.insert(e.path().filename().string());
  EXPECT_EQ(files, stored);
}

// A real textured upload: every texture the baked levels name is served where their relative URIs
// point. Skipped while the pipeline does not bake (before run_pipeline(PipelineInput) does).
TEST_F(ServerTest, TexturedUploadServesItsBakedTextures) {
  const std::string asset = pdemesh::test::source_dir() + "/tests/data/appearance/checker_sphere.glb";
  ServerProcess& s = start_server();
  auto c = s.client();
  const Upload u = post_model(*c, read_bytes(asset), "levels=2");
  ASSERT_EQ(u.status, 202) << u.body.dump();
  const std::string id = job_id(u);
  ASSERT_EQ(wait_terminal(*c, id).value("status", ""), "succeeded");
  const json m = get_json(*c, "/v1/jobs/" + id + "/manifest");
  if (m["textures"].empty()) GTEST_SKIP() << "this build's pipeline did not bake checker_sphere.glb";
  std::set<std::string> listed;
  for (const json& t : m["textures"]) {
    int status = 0;
    std::string type;
    const std::string bytes = fetch(*c, t["url"], &status, &type);
    EXPECT_EQ(status, 200) << t.dump();
    EXPECT_EQ(type, t["media_type"]);
    EXPECT_EQ(bytes.size(), t["bytes"].get<std::size_t>());
    listed.insert(t["file"].get<std::string>());
  }
  for (const json& l : m["levels"]) {
    int status = 0;
    const std::string glb = fetch(*c, l["url"], &status);
    ASSERT_EQ(status, 200);
    std::uint32_t length = 0;
    std::memcpy(&length, glb.data() + 12, 4);
    const json doc = json::parse(glb.substr(20, length), nullptr, false);
    for (const json& image : doc.value("images", json::array())) {
      const std::string uri = image.value("uri", "");
      EXPECT_TRUE(listed.count(uri)) << "level " << l["level"] << " names " << uri;
      // Resolved against the level's own URL, as a viewer does.
      fetch(*c, "/v1/jobs/" + id + "/levels/" + uri, &status);
      EXPECT_EQ(status, 200) << uri;
    }
  }
}

}  // namespace
