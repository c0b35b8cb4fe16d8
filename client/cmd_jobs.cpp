// The CLI side of the remeshing service: submit, status, wait, download, cancel. A thin HTTP client
// of proto/openapi.yaml; `download` writes the same OUTDIR layout as `pdemesh remesh` through the
// same write_output_dir, so a local run and a server job leave identical folders.
#include <sys/random.h>
#include <unistd.h>

#include <httplib.h>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/args.h"
#include "client/cli_util.h"
#include "client/commands.h"
#include "core/output_dir.h"
#include "core/pipeline.h"

namespace pdemesh::cli {
namespace {

using nlohmann::json;

constexpr int kExitHttp = kExitNetwork;
// Poll interval of `wait`: responsive for small jobs, negligible load for long ones.
constexpr double kPollSeconds = 0.5;
// A POST is retried (same Idempotency-Key, so never twice accepted) when the connection fails.
constexpr int kUploadAttempts = 3;

struct Common {
  std::string server;
  std::string token;
  bool json = false;
  double timeout = 0;  // wait: 0 = forever
  std::vector<std::string> positional;
  std::string out_dir;
  wire::JobOptions options;  // submit
  bool wait = false;
};

std::string env_or(const char* name, const char* fallback) {
  const char* v = std::getenv(name);
  return v && *v ? v : fallback;
}

void error_line(const std::string& code, const std::string& message) { print_error(code, message); }

// The flags every service command shares; `what` adds the command's own.
enum Extra : unsigned { kNone = 0, kTimeout = 1, kOutDir = 2, kSubmit = 4 };

ArgParser make_parser(Common& c, const std::string& synopsis, unsigned extra, std::size_t positionals,
                      const std::string& positional_names) {
  c.server = env_or("PDEMESH_SERVER", "http://127.0.0.1:8080");
  c.token = env_or("PDEMESH_TOKEN", "");
  ArgParser args(synopsis);
  args.value("--server", "URL", &c.server,
             "service address (default $PDEMESH_SERVER or http://127.0.0.1:8080)");
  args.value("--token", "TOKEN", &c.token, "bearer token (default $PDEMESH_TOKEN)");
  args.flag("--json", &c.json, "machine-readable output on stdout");
  if (extra & kSubmit) {
    args.job_options(&c.options);
    args.flag("--wait", &c.wait, "follow the job to its end (exit 0 succeeded, 1 failed, 4 timeout)");
  }
  if (extra & kTimeout) args.positive_number("--timeout", "S", &c.timeout, "give up waiting after S seconds");
  if (extra & kOutDir)
    args.value("--output", "OUTDIR", &c.out_dir, "download the levels, manifest and report here", "-o");
  args.positionals(&c.positional, positionals, positionals, positional_names);
  return args;
}

std::unique_ptr<httplib::Client> make_client(const Common& c, int read_timeout_s) {
  auto cli = std::make_unique<httplib::Client>(c.server);
  cli->set_connection_timeout(5, 0);
  cli->set_read_timeout(read_timeout_s, 0);
  cli->set_write_timeout(60, 0);
  if (!c.token.empty()) cli->set_bearer_token_auth(c.token);
  return cli;
}

// Prints a problem+json answer (or a bare status) and returns the HTTP exit code.
int http_failure(const httplib::Result& r, const std::string& what) {
  if (!r) {
    error_line("network", what + ": " + httplib::to_string(r.error()));
    return kExitHttp;
  }
  json p = json::parse(r->body, nullptr, false);
  if (p.is_object() && p.contains("code")) {
    std::string detail = p.value("detail", "");
    if (p.contains("issues") && p["issues"].is_array() && !p["issues"].empty() &&
        p["issues"][0].is_string() && p["issues"][0].get<std::string>() != detail) {
      detail += " (" + p["issues"][0].get<std::string>() + ")";
    }
    error_line(p.value("code", "http_error"), detail + " [HTTP " + std::to_string(r->status) + "]");
  } else {
    error_line("http_error", what + ": HTTP " + std::to_string(r->status));
  }
  return kExitHttp;
}

std::string random_key() {
  unsigned char b[16];
  if (::getrandom(b, sizeof b, 0) != static_cast<ssize_t>(sizeof b)) {
    for (auto& x : b) x = static_cast<unsigned char>(std::rand());
  }
  std::string s;
  static const char* hex = "0123456789abcdef";
  for (unsigned char x : b) {
    s += hex[x >> 4];
    s += hex[x & 15];
  }
  return s;
}

bool valid_id(const std::string& id) {
  if (id.size() != 32) return false;
  for (char ch : id) {
    if (!((ch >= '0' && ch <= '9') || (ch >= 'a' && ch <= 'f'))) return false;
  }
  return true;
}

void print_job_line(const json& j) {
  std::printf("%s %s", j.value("id", "").c_str(), j.value("status", "").c_str());
  if (j.contains("stage") && j["stage"].is_string())
    std::printf(" stage=%s", j["stage"].get<std::string>().c_str());
  if (j.contains("progress") && j["progress"].is_number())
    std::printf(" progress=%.0f%%", j["progress"].get<double>());
  std::printf(" levels_ready=%d", j.value("levels_ready", 0));
  if (j.contains("error") && j["error"].is_object()) {
    std::printf(" error=%s (%s)", j["error"].value("code", "").c_str(),
                j["error"].value("detail", "").c_str());
  }
  std::printf("\n");
}

// Follows a job to its end. Returns the exit code; `final_job` gets the last job document.
int follow(const Common& c, const std::string& id, json& final_job) {
  auto cli = make_client(c, 30);
  const bool tty = ::isatty(2) == 1;
  const auto start = std::chrono::steady_clock::now();
  int last_width = 0;
  while (true) {
    auto r = cli->Get("/v1/jobs/" + id);
    if (!r || r->status != 200) {
      if (tty && last_width) std::fprintf(stderr, "\n");
      return http_failure(r, "cannot read the job");
    }
    json j = json::parse(r->body, nullptr, false);
    if (!j.is_object()) {
      error_line("bad_response", "the server sent a job document that is not JSON");
      return kExitHttp;
    }
    const std::string status = j.value("status", "");
    if (tty) {
      const double p = j.contains("progress") && j["progress"].is_number() ? j["progress"].get<double>() : 0;
      const int filled = static_cast<int>(p / 100 * 30);
      std::string bar(static_cast<std::size_t>(std::clamp(filled, 0, 30)), '#');
      bar.resize(30, '.');
      const std::string stage =
          j.contains("stage") && j["stage"].is_string() ? j["stage"].get<std::string>() : status;
      char line[160];
      last_width = std::snprintf(line, sizeof line, "\r[%s] %3.0f%% %-20s", bar.c_str(), p, stage.c_str());
      std::fputs(line, stderr);
      std::fflush(stderr);
    }
    if (status == "succeeded" || status == "failed" || status == "canceled") {
      if (tty) std::fprintf(stderr, "\n");
      final_job = j;
      if (status == "succeeded") return kExitOk;
      if (j.contains("error") && j["error"].is_object()) {
        error_line(j["error"].value("code", "job_failed"), j["error"].value("detail", "the job " + status));
      } else {
        error_line("job_" + status, "the job " + status);
      }
      return kExitFailed;
    }
    if (c.timeout > 0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() > c.timeout) {
      if (tty) std::fprintf(stderr, "\n");
      error_line("timeout",
                 "the job did not finish within " + std::to_string(c.timeout) + " s (it keeps running)");
      final_job = j;
      return kExitTimeout;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(kPollSeconds));
  }
}

double figure(const json& l, const char* key) {
  return l.contains(key) && l[key].is_number() ? l[key].get<double>() : -1;
}

int download(const Common& c, const std::string& id, const std::string& out_dir) {
  auto cli = make_client(c, 120);
  auto m = cli->Get("/v1/jobs/" + id + "/manifest");
  if (!m || m->status != 200) return http_failure(m, "cannot read the manifest");
  json manifest = json::parse(m->body, nullptr, false);
  if (!manifest.is_object() || !manifest.value("complete", false)) {
    error_line("job_not_finished",
               "the job has not succeeded (status: " +
                   (manifest.is_object() ? manifest.value("status", "?") : std::string("?")) + ")");
    return kExitFailed;
  }
  std::vector<LevelArtifact> levels;
  for (const json& l : manifest.value("levels", json::array())) {
    const std::string url = l.value("url", "");
    auto r = cli->Get(url);
    if (!r || r->status != 200) return http_failure(r, "cannot download " + url);
    LevelArtifact a;
    a.level = l.value("level", 0);
    // Checked again by write_output_dir: a name from the server never leaves OUTDIR.
    a.file = l.value("file", level_file_name(a.level, OutputFormat::glb));
    a.bytes.assign(r->body.begin(), r->body.end());
    a.vertices = l.value("vertices", std::size_t{0});
    a.faces = l.value("faces", std::size_t{0});
    a.hausdorff_percent = figure(l, "hausdorff_percent");
    a.rms_percent = figure(l, "rms_percent");
    a.min_quality = figure(l, "min_quality");
    a.mean_quality = figure(l, "mean_quality");
    if (l.contains("stream_end") && l["stream_end"].is_number_unsigned())
      a.stream_end = l["stream_end"].get<std::size_t>();
    if (l.contains("bytes") && l["bytes"].is_number_unsigned() &&
        l["bytes"].get<std::size_t>() != a.bytes.size()) {
      error_line("download_corrupt", "level " + std::to_string(a.level) +
                                         " arrived with a different size than the manifest says");
      return kExitHttp;
    }
    levels.push_back(std::move(a));
  }
  // The textures the levels name by relative URI, so that OUTDIR opens like a local remesh's.
  std::vector<SharedFile> textures;
  for (const json& t : manifest.value("textures", json::array())) {
    if (!t.is_object()) continue;
    const std::string url = t.value("url", "");
    auto r = cli->Get(url);
    if (!r || r->status != 200) return http_failure(r, "cannot download " + url);
    SharedFile f;
    // Checked again by write_output_dir: a name from the server never leaves OUTDIR.
    f.file = t.value("file", "");
    f.media_type = t.value("media_type", "");
    f.role = t.value("role", "");
    f.bytes.assign(r->body.begin(), r->body.end());
    if (t.contains("bytes") && t["bytes"].is_number_unsigned() &&
        t["bytes"].get<std::size_t>() != f.bytes.size()) {
      error_line("download_corrupt",
                 "texture " + f.file + " arrived with a different size than the manifest says");
      return kExitHttp;
    }
    textures.push_back(std::move(f));
  }
  // The progressive stream (levels.pdms), when the job has one.
  StreamArtifact stream;
  if (manifest.contains("stream") && manifest["stream"].is_object()) {
    const json& sj = manifest["stream"];
    const std::string url = sj.value("url", "");
    auto r = cli->Get(url);
    if (!r || r->status != 200) return http_failure(r, "cannot download " + url);
    // Checked again by write_output_dir: only levels.pdms.
    stream.file = sj.value("file", "");
    stream.bytes.assign(r->body.begin(), r->body.end());
    if (sj.contains("bytes") && sj["bytes"].is_number_unsigned() &&
        sj["bytes"].get<std::size_t>() != stream.bytes.size()) {
      error_line("download_corrupt", "the stream arrived with a different size than the manifest says");
      return kExitHttp;
    }
  }
  auto rep = cli->Get("/v1/jobs/" + id + "/report");
  if (!rep || rep->status != 200) return http_failure(rep, "cannot download the report");
  Status st = write_output_dir(out_dir, levels, textures, rep->body, &stream);
  if (!st.ok()) {
    error_line(st.error().code, st.error().message);
    return kExitFailed;
  }
  if (!c.json) {
    std::fprintf(stderr, "pdemesh: wrote %zu level(s), %zu texture(s), manifest.json and report.json to %s\n",
                 levels.size(), textures.size(), out_dir.c_str());
  }
  return kExitOk;
}

std::string content_type_for(const std::string& path) {
  auto ends = [&](const char* ext) {
    const std::size_t n = std::strlen(ext);
    if (path.size() < n) return false;
    std::string tail = path.substr(path.size() - n);
    for (auto& ch : tail) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    return tail == ext;
  };
  if (ends(".glb")) return "model/gltf-binary";
  if (ends(".gltf")) return "model/gltf+json";
  return "application/octet-stream";
}

int need_id(const Common& c) {
  if (!valid_id(c.positional[0])) {
    error_line("usage", "a job id is 32 hexadecimal digits");
    return kExitUsage;
  }
  return kExitOk;
}

}  // namespace

int cmd_submit(int argc, char** argv) {
  Common c;
  ArgParser args = make_parser(
      c,
      "pdemesh submit INPUT [--levels L] [--base-faces N] [--fit pde|surface] [--format glb|obj|ply]\n"
      "                      [--compression draco|none] [--quantization BITS] [--wait [--timeout S]] [-o "
      "OUTDIR]",
      kSubmit | kTimeout | kOutDir, 1, "INPUT");
  args.epilog(
      "Uploads INPUT (.glb, .gltf with data: URIs, .drc, .obj, .ply, .off, .stl) and prints the job id.");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  // Refused here what the server would refuse, before the upload.
  if (Status s = c.options.check(); !s) {
    print_error(s.error());
    return kExitUsage;
  }
  if (!c.out_dir.empty() && !c.wait) c.wait = true;  // -o implies waiting for the result
  std::ifstream in(c.positional[0], std::ios::binary);
  if (!in) {
    error_line("input_unreadable", "cannot open " + c.positional[0]);
    return kExitUsage;
  }
  std::ostringstream buf;
  buf << in.rdbuf();
  const std::string body = buf.str();

  httplib::Params params;
  for (const auto& [name, value] : c.options.given_values()) params.emplace(name, value);
  const std::string path = httplib::append_query_params("/v1/jobs", params);
  httplib::Headers headers = {{"Idempotency-Key", random_key()}};

  auto cli = make_client(c, 120);
  httplib::Result r{nullptr, httplib::Error::Unknown};
  for (int attempt = 0; attempt < kUploadAttempts; ++attempt) {
    r = cli->Post(path, headers, body, content_type_for(c.positional[0]));
    if (r) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(500 * (attempt + 1)));
  }
  if (!r || (r->status != 202 && r->status != 200)) return http_failure(r, "upload failed");
  json job = json::parse(r->body, nullptr, false);
  const std::string id = job.is_object() ? job.value("id", "") : "";
  if (!valid_id(id)) {
    error_line("bad_response", "the server's answer holds no job id");
    return kExitHttp;
  }
  if (!c.wait) {
    if (c.json)
      std::printf("%s\n", job.dump().c_str());
    else
      std::printf("%s\n", id.c_str());
    return kExitOk;
  }
  json final_job;
  const int rc = follow(c, id, final_job);
  if (rc == kExitOk && !c.out_dir.empty()) {
    const int d = download(c, id, c.out_dir);
    if (d != kExitOk) return d;
  }
  if (c.json)
    std::printf("%s\n", final_job.dump().c_str());
  else
    std::printf("%s\n", id.c_str());
  return rc;
}

int cmd_status(int argc, char** argv) {
  Common c;
  ArgParser args = make_parser(c, "pdemesh status ID [--json]", kNone, 1, "ID");
  args.epilog("Prints the job's status.");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (int rc = need_id(c)) return rc;
  auto cli = make_client(c, 30);
  auto r = cli->Get("/v1/jobs/" + c.positional[0]);
  if (!r || r->status != 200) return http_failure(r, "cannot read the job");
  json j = json::parse(r->body, nullptr, false);
  if (c.json)
    std::printf("%s\n", r->body.c_str());
  else if (j.is_object())
    print_job_line(j);
  return kExitOk;
}

int cmd_wait(int argc, char** argv) {
  Common c;
  ArgParser args = make_parser(c, "pdemesh wait ID [--timeout S] [--json]", kTimeout, 1, "ID");
  args.epilog("Waits for the job to end: exit 0 succeeded, 1 failed or canceled, 4 timeout.");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (int rc = need_id(c)) return rc;
  json final_job;
  const int rc = follow(c, c.positional[0], final_job);
  if (rc == kExitHttp) return rc;
  if (c.json)
    std::printf("%s\n", final_job.dump().c_str());
  else if (final_job.is_object())
    print_job_line(final_job);
  return rc;
}

int cmd_download(int argc, char** argv) {
  Common c;
  ArgParser args = make_parser(c, "pdemesh download ID -o OUTDIR", kOutDir, 1, "ID");
  args.epilog(
      "Writes OUTDIR/level_<k>.<format>, the job's texture files, manifest.json and report.json (the\n"
      "`pdemesh remesh` layout).");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (int rc = need_id(c)) return rc;
  if (c.out_dir.empty()) {
    error_line("usage", "download needs -o OUTDIR");
    return kExitUsage;
  }
  return download(c, c.positional[0], c.out_dir);
}

int cmd_cancel(int argc, char** argv) {
  Common c;
  ArgParser args = make_parser(c, "pdemesh cancel ID [--json]", kNone, 1, "ID");
  args.epilog("Cancels a queued or running job; deletes a finished one.");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (int rc = need_id(c)) return rc;
  auto cli = make_client(c, 30);
  auto r = cli->Delete("/v1/jobs/" + c.positional[0]);
  if (!r || (r->status != 200 && r->status != 204)) return http_failure(r, "cannot cancel the job");
  if (r->status == 204) {
    if (c.json)
      std::printf("{\"id\":\"%s\",\"deleted\":true}\n", c.positional[0].c_str());
    else
      std::printf("%s deleted\n", c.positional[0].c_str());
    return kExitOk;
  }
  if (c.json)
    std::printf("%s\n", r->body.c_str());
  else {
    json j = json::parse(r->body, nullptr, false);
    if (j.is_object()) print_job_line(j);
  }
  return kExitOk;
}

}  // namespace pdemesh::cli
