#include "server/http_api.h"

#include <fcntl.h>
#include <unistd.h>

#include <httplib.h>
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/level_encoder.h"
#include "core/stream.h"
#include "proto/wire.h"
#include "server/http_guard.h"
#include "server/job_service.h"
#include "server/upload_gate.h"
#include "server/util.h"

namespace pdemesh::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using wire::JobRecord;
using wire::JobStatus;

// Bodies of requests other than uploads are tiny; anything larger is refused before it is read.
constexpr std::uint64_t kMaxSmallBody = 64 * 1024;
constexpr std::size_t kMaxIdempotencyKey = 200;
// A refused upload's body is read and discarded up to this size before the answer, so closing the
// connection cannot reset it (TCP RST on unread data) before the client has read the answer;
// larger bodies are refused at once (clients that send Expect: 100-continue never send them).
constexpr std::uint64_t kDrainLimit = 8ull << 20;
// All refused bodies together are read at most this fast (server/upload_gate.h, DrainPace).
constexpr double kDrainBytesPerSecond = 100.0 * (1 << 20);
// Room an upload must leave on the data folder's file system beyond its own bytes (the job's
// description and state, the first levels), or it is refused with 507 before its body is read.
constexpr std::uint64_t kStorageReserve = 1 << 20;
// Seconds a client should wait before the first poll of a new job.
constexpr int kPollAfterSeconds = 1;
// Retry-After of a 503 server_busy. An active upload takes a few tenths of a second, but a client
// refused while its body was sent has sent it anyway (without Expect: 100-continue the server
// must take it to answer): asked back after 1 s, fifty such clients spent more of the cores
// sending refused bodies than the accepted ones got.
constexpr int kBusyRetryAfterSeconds = 2;
// SSE: a comment line this often keeps proxies and the client's read timeout from dropping the
// stream while a long stage produces no events.
constexpr double kSseKeepAliveSeconds = 4.0;

thread_local double t_request_start = 0;

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return {};
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

void send_problem(httplib::Response& res, wire::Problem p) {
  res.status = p.status;
  if (p.retry_after) res.set_header("Retry-After", std::to_string(*p.retry_after));
  res.set_header("Cache-Control", "no-store");
  res.set_content(wire::problem_json(p), wire::kProblemContentType);
}

void send_problem(httplib::Response& res, int status, const std::string& code, const std::string& detail,
                  const std::string& instance) {
  wire::Problem p;
  p.status = status;
  p.code = code;
  p.detail = detail;
  p.instance = instance;
  send_problem(res, std::move(p));
}

// A refusal whose body is still on the wire: the connection ends once the answer is out
// (server/http_guard.h), or cpp-httplib would parse the unread body as further requests.
void close_after(const httplib::Request& req, httplib::Response&) { end_connection_after_answer(req); }

void send_json(httplib::Response& res, int status, const std::string& body) {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(body, "application/json");
}

// Each active upload keeps a core busy (hash, staging write, its validation process), so by default
// as many at once as there are cores: more would share them and all be accepted late.
int active_upload_limit(const ServiceOptions& o) {
  if (o.max_active_uploads > 0) return o.max_active_uploads;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

// 507 insufficient_storage: the data folder's file system is full (or nearly: see kStorageReserve).
wire::Problem storage_problem() {
  wire::Problem p;
  p.status = 507;
  p.code = "insufficient_storage";
  p.detail = "the server's data folder is full; retry once space is freed";
  p.retry_after = 30;
  return p;
}

class Api {
 public:
  Api(JobService& jobs, ApiOptions options)
      : jobs_(jobs), options_(std::move(options)), uploads_(active_upload_limit(jobs.options())) {}

  void install(httplib::Server& s) {
    s.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      t_request_start = monotonic_seconds();
      return pre_route(req, res);
    });
    s.set_post_routing_handler(
        [this](const httplib::Request& req, httplib::Response& res) { add_common_headers(req, res); });
    s.set_expect_100_continue_handler(
        [this](const httplib::Request& req, httplib::Response& res) { return expect_continue(req, res); });
    s.set_logger([this](const httplib::Request& req, const httplib::Response& res) { access_log(req, res); });
    s.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty() || res.is_chunked_content_provider_) return;
      std::string code = "http_error";
      std::string detail = "the request failed";
      if (res.status == 404) {
        code = "route_not_found";
        detail = "no resource at this path (the API lives under /v1/)";
      } else if (res.status == 400) {
        code = "bad_request";
        detail = "the request could not be parsed";
      } else if (res.status == 413) {
        code = "upload_too_large";
        detail = "the request body is too large";
      } else if (res.status == 416) {
        code = "range_not_satisfiable";
        detail = "the Range header does not fit the resource";
      } else if (res.status >= 500) {
        code = "internal_error";
        detail = "an internal error occurred";
      }
      send_problem(res, res.status, code, detail, req.path);
    });
    s.set_exception_handler([](const httplib::Request& req, httplib::Response& res, std::exception_ptr) {
      send_problem(res, 500, "internal_error", "an internal error occurred", req.path);
    });

    if (!options_.web_root.empty()) {
      // Only the page (web/viewer) and three.js are served, never the rest of node_modules. three.js
      // first: the general /viewer mount would otherwise shadow the vendor folder.
      // Trailing slashes: cpp-httplib 0.11.4 does not map "/viewer/" to index.html under a
      // "/viewer" mount point.
      s.set_mount_point("/viewer/vendor/three/",
                        (fs::path(options_.web_root) / "node_modules" / "three").string());
      s.set_mount_point("/viewer/", (fs::path(options_.web_root) / "viewer").string());
      s.set_file_extension_and_mimetype_mapping("mjs", "text/javascript");
      s.set_file_extension_and_mimetype_mapping("wasm", "application/wasm");
      s.set_file_extension_and_mimetype_mapping("glb", "model/gltf-binary");
      s.Get("/viewer", [](const httplib::Request&, httplib::Response& res) { res.set_redirect("/viewer/"); });
    }

    s.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
      send_json(res, 200, json{{"status", "ok"}, {"pid", ::getpid()}}.dump());
    });
    s.Get("/readyz", [this](const httplib::Request& req, httplib::Response& res) {
      const auto snap = jobs_.snapshot();
      if (!jobs_.accepting()) {
        wire::Problem p;
        p.status = 503;
        p.code = "not_ready";
        p.detail = "the server is not accepting jobs (queue full or shutting down)";
        if (auto why = jobs_.unavailable()) p.detail = "the server is not accepting jobs: " + why->message;
        p.instance = req.path;
        p.retry_after = jobs_.retry_after_seconds();
        send_problem(res, p);
        return;
      }
      send_json(res, 200,
                json{{"status", "ready"},
                     {"queue_depth", snap.queue_depth},
                     {"queue_capacity", jobs_.options().queue_size}}
                    .dump());
    });
    s.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) { metrics(res); });
    // The job options, their defaults and ranges (proto/job_options.h): what a client or a form
    // needs to build a valid upload.
    s.Get(wire::kOptionsPath, [](const httplib::Request&, httplib::Response& res) {
      res.status = 200;
      res.set_header("Cache-Control", "public, max-age=300");
      res.set_content(wire::job_option_table_json(), "application/json");
    });

    s.Post("/v1/jobs", [this](const httplib::Request& req, httplib::Response& res,
                              const httplib::ContentReader& reader) { create_job(req, res, reader); });
    s.Get(R"(/v1/jobs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      with_job(req, res, [&](const JobRecord& job) {
        send_json(res, 200, wire::job_public_json(job, manifest_with_urls(job), jobs_.expires_at_ms(job)));
      });
    });
    s.Get(R"(/v1/jobs/([^/]+)/manifest)", [this](const httplib::Request& req, httplib::Response& res) {
      with_job(req, res, [&](const JobRecord& job) {
        send_json(res, 200, wire::public_manifest_json(job, jobs_.stored_manifest(job)));
      });
    });
    s.Get(R"(/v1/jobs/([^/]+)/report)", [this](const httplib::Request& req, httplib::Response& res) {
      with_job(req, res, [&](const JobRecord& job) {
        auto report = jobs_.stored_report(job);
        if (!report) {
          send_problem(res, 404, "report_not_ready",
                       "the report exists once the job has succeeded (status: " +
                           std::string(wire::to_string(job.status)) + ")",
                       req.path);
          return;
        }
        send_json(res, 200, *report);
      });
    });
    s.Get(R"(/v1/jobs/([^/]+)/levels/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      const httplib::Ranges ranges = take_ranges(req);
      with_job(req, res, [&](const JobRecord& job) { serve_level(req, res, job, ranges); });
    });
    s.Get(R"(/v1/jobs/([^/]+)/stream)", [this](const httplib::Request& req, httplib::Response& res) {
      const httplib::Ranges ranges = take_ranges(req);
      with_job(req, res, [&](const JobRecord& job) { serve_stream(req, res, job, ranges); });
    });
    s.Get(R"(/v1/jobs/([^/]+)/input)", [this](const httplib::Request& req, httplib::Response& res) {
      const httplib::Ranges ranges = take_ranges(req);
      with_job(req, res, [&](const JobRecord& job) { serve_input(req, res, job, ranges); });
    });
    s.Get(R"(/v1/jobs/([^/]+)/events)", [this](const httplib::Request& req, httplib::Response& res) {
      with_job(req, res, [&](const JobRecord& job) { serve_events(req, res, job); });
    });
    s.Delete(R"(/v1/jobs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      std::string owner;
      if (!authenticate(req, res, owner)) return;
      const std::string id = req.matches[1];
      JobRecord after;
      switch (jobs_.cancel_or_delete(id, owner, &after)) {
        case JobService::DeleteOutcome::canceled:
          send_json(res, 200, wire::job_public_json(after, {}, jobs_.expires_at_ms(after)));
          return;
        case JobService::DeleteOutcome::deleted: res.status = 204; return;
        case JobService::DeleteOutcome::not_found: not_found(req, res); return;
      }
    });
    s.Options(R"(.*)", [this](const httplib::Request& req, httplib::Response& res) {
      res.status = 204;
      if (origin_allowed(req)) {
        res.set_header("Access-Control-Allow-Methods", "GET, POST, DELETE, OPTIONS");
        res.set_header("Access-Control-Allow-Headers",
                       "Authorization, Content-Type, Idempotency-Key, Range, If-None-Match");
        res.set_header("Access-Control-Max-Age", "600");
      }
    });
  }

 private:
  httplib::Server::HandlerResponse pre_route(const httplib::Request& req, httplib::Response& res) {
    using HR = httplib::Server::HandlerResponse;
    // cpp-httplib 0.11.4 compresses text with brotli at quality 11 whenever the client offers "br":
    // about 6 s for three.js (1.3 MB) on every page load. The viewer's files are offered gzip only.
    if (req.path.rfind("/viewer/", 0) == 0 && req.has_header("Accept-Encoding")) {
      const bool gzip = req.get_header_value("Accept-Encoding").find("gzip") != std::string::npos;
      auto& headers = const_cast<httplib::Request&>(req).headers;
      headers.erase("Accept-Encoding");
      if (gzip) headers.emplace("Accept-Encoding", "gzip");
    }
    // cpp-httplib 0.11.4 reads chunked bodies without the payload limit and inflates
    // Content-Encoding bodies without a bound: both are refused before any byte is read.
    if (req.has_header("Transfer-Encoding")) {
      send_problem(res, 411, "chunked_upload_refused",
                   "Transfer-Encoding is not accepted; send the body with a Content-Length", req.path);
      close_after(req, res);
      return HR::Handled;
    }
    const bool upload = req.method == "POST" && req.path == "/v1/jobs";
    if (req.has_header("Content-Encoding") && lower(req.get_header_value("Content-Encoding")) != "identity") {
      send_problem(res, 415, "content_encoding_unsupported",
                   "Content-Encoding is not accepted; upload the model uncompressed", req.path);
      close_after(req, res);
      return HR::Handled;
    }
    const std::string cl = req.get_header_value("Content-Length");
    std::uint64_t length = 0;
    if (!cl.empty()) {
      if (cl.size() > 19 || cl.find_first_not_of("0123456789") != std::string::npos) {
        send_problem(res, 400, "bad_content_length", "the Content-Length header is not a number", req.path);
        close_after(req, res);
        return HR::Handled;
      }
      length = std::stoull(cl);
    }
    if (upload) {
      // Checked here, before the body, so a bad key costs no upload.
      const std::string key = req.get_header_value("Idempotency-Key");
      if (key.size() > kMaxIdempotencyKey ||
          std::any_of(key.begin(), key.end(), [](unsigned char c) { return c < 0x21 || c > 0x7e; })) {
        send_problem(res, 400, "invalid_idempotency_key",
                     "Idempotency-Key must be 1 to 200 visible ASCII characters", req.path);
        close_after(req, res);
        return HR::Handled;
      }
      if (cl.empty()) {
        send_problem(res, 411, "length_required", "uploads need a Content-Length header", req.path);
        close_after(req, res);
        return HR::Handled;
      }
      if (length > options_.max_upload_bytes) {
        wire::Problem p;
        p.status = 413;
        p.code = "upload_too_large";
        p.detail = "the upload is " + std::to_string(length) + " bytes; the limit is " +
                   std::to_string(options_.max_upload_bytes) + " bytes";
        p.instance = req.path;
        p.limit = options_.max_upload_bytes;
        send_problem(res, p);
        close_after(req, res);
        ++jobs_.metrics().uploads_rejected;
        return HR::Handled;
      }
    } else if (length > kMaxSmallBody) {
      wire::Problem p;
      p.status = 413;
      p.code = "body_too_large";
      p.detail = "this endpoint takes no request body";
      p.instance = req.path;
      p.limit = kMaxSmallBody;
      send_problem(res, p);
      close_after(req, res);
      return HR::Handled;
    }
    return HR::Unhandled;
  }

  bool origin_allowed(const httplib::Request& req) const {
    const std::string origin = req.get_header_value("Origin");
    if (origin.empty()) return false;
    for (const auto& o : options_.cors_origins) {
      if (o == "*" || o == origin) return true;
    }
    return false;
  }

  void add_common_headers(const httplib::Request& req, httplib::Response& res) const {
    res.set_header("X-Content-Type-Options", "nosniff");
    if (!options_.cors_origins.empty()) res.set_header("Vary", "Origin");
    if (origin_allowed(req)) {
      res.set_header("Access-Control-Allow-Origin", req.get_header_value("Origin"));
      res.set_header("Access-Control-Expose-Headers",
                     "ETag, Location, Retry-After, Content-Range, Content-Length, Accept-Ranges");
    }
  }

  void access_log(const httplib::Request& req, const httplib::Response& res) {
    const double ms = t_request_start > 0 ? (monotonic_seconds() - t_request_start) * 1000 : 0;
    {
      std::lock_guard lock(http_mutex_);
      ++http_requests_[res.status];
    }
    char ms_text[32];
    std::snprintf(ms_text, sizeof ms_text, "%.2f", ms);
    log_line("access", "\"method\":" + json_string(req.method) + ",\"path\":" + json_string(req.path) +
                           ",\"status\":" + std::to_string(res.status) +
                           ",\"bytes_out\":" + std::to_string(res.body.size()) + ",\"ms\":" + ms_text +
                           ",\"remote\":" + json_string(req.remote_addr));
  }

  // Fills `owner` (the token digest, or empty when the server is open). Answers 401 on failure.
  bool authenticate(const httplib::Request& req, httplib::Response& res, std::string& owner) const {
    owner.clear();
    if (options_.token_digests.empty()) return true;
    const std::string auth = req.get_header_value("Authorization");
    if (auth.size() > 7 && lower(auth.substr(0, 7)) == "bearer ") {
      const std::string digest = sha256_hex(trim(auth.substr(7)));
      if (options_.token_digests.count(digest)) {
        owner = digest;
        return true;
      }
    }
    send_problem(res, 401, "unauthorized", "a valid bearer token is required (Authorization: Bearer <token>)",
                 req.path);
    res.set_header("WWW-Authenticate", "Bearer realm=\"pdemesh\"");
    return false;
  }

  void not_found(const httplib::Request& req, httplib::Response& res) const {
    // A job store that cannot be asked (Redis away) must not look like a job that does not exist.
    if (auto why = jobs_.unavailable()) {
      wire::Problem p;
      p.status = 503;
      p.code = why->code;
      p.detail = why->message;
      p.instance = req.path;
      p.retry_after = jobs_.retry_after_seconds();
      send_problem(res, p);
      return;
    }
    send_problem(res, 404, "job_not_found", "no such job (it may have expired or been deleted)", req.path);
  }

  template <class F>
  void with_job(const httplib::Request& req, httplib::Response& res, F&& f) {
    std::string owner;
    if (!authenticate(req, res, owner)) return;
    const std::string id = req.matches[1];
    if (!is_job_id(id)) return not_found(req, res);
    auto job = jobs_.get(id, owner);
    if (!job) return not_found(req, res);
    f(*job);
  }

  std::string manifest_with_urls(const JobRecord& job) const {
    const std::string stored = jobs_.stored_manifest(job);
    if (stored.empty()) return {};
    return wire::public_manifest_json(job, stored);
  }

  static std::uint64_t content_length(const httplib::Request& req) {
    const std::string cl = req.get_header_value("Content-Length");
    return cl.empty() ? 0 : std::stoull(cl);  // digits only: checked in pre_route
  }

  // 503 server_busy: as many uploads as the server validates at once are being read or validated
  // (server/upload_gate.h). Accepting more would only make every one of them late.
  static wire::Problem busy_problem() {
    wire::Problem p;
    p.status = 503;
    p.code = "server_busy";
    p.detail = "the server is reading and validating as many uploads as it can at once; retry shortly";
    p.retry_after = kBusyRetryAfterSeconds;
    return p;
  }

  bool room_for(std::uint64_t upload_bytes) const {
    const auto free = free_bytes(jobs_.options().data_dir);
    return !free || *free >= upload_bytes + kStorageReserve;
  }

  // Answers Expect: 100-continue with the final refusal when the upload would be refused anyway,
  // so the client never sends the body.
  int expect_continue(const httplib::Request& req, httplib::Response& res) {
    if (req.method != "POST" || req.path != "/v1/jobs") return 100;
    std::string owner;
    if (!authenticate(req, res, owner)) return 401;
    const std::string cl = req.get_header_value("Content-Length");
    if (!cl.empty() && cl.size() <= 19 && cl.find_first_not_of("0123456789") == std::string::npos &&
        std::stoull(cl) > options_.max_upload_bytes) {
      wire::Problem p;
      p.status = 413;
      p.code = "upload_too_large";
      p.detail = "the upload is " + cl + " bytes; the limit is " + std::to_string(options_.max_upload_bytes) +
                 " bytes";
      p.instance = req.path;
      p.limit = options_.max_upload_bytes;
      send_problem(res, p);
      ++jobs_.metrics().uploads_rejected;
      return 413;
    }
    if (!jobs_.accepting()) {
      wire::Problem p;
      p.status = 503;
      p.code = "queue_full";
      p.detail = "the job queue is full; retry later";
      p.instance = req.path;
      p.retry_after = jobs_.retry_after_seconds();
      send_problem(res, p);
      ++jobs_.metrics().uploads_rejected;
      return 503;
    }
    if (!room_for(content_length(req))) {
      wire::Problem p = storage_problem();
      p.instance = req.path;
      send_problem(res, p);
      ++jobs_.metrics().uploads_rejected;
      return 507;
    }
    if (!uploads_.would_admit(content_length(req))) {
      wire::Problem p = busy_problem();
      p.instance = req.path;
      send_problem(res, p);
      ++jobs_.metrics().uploads_rejected;
      return 503;
    }
    return 100;
  }

  void create_job(const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader) {
    std::string owner;
    if (!authenticate(req, res, owner)) {
      if (content_length(req) <= kDrainLimit) reader([](const char*, std::size_t) { return true; });
      close_after(req, res);
      return;
    }
    bool body_consumed = false;
    auto reject = [&](wire::Problem p) {
      if (!body_consumed && content_length(req) <= kDrainLimit) {
        reader([this](const char*, std::size_t len) {
          drains_.take(len);
          return true;
        });
        body_consumed = true;
      }
      ++jobs_.metrics().uploads_rejected;
      p.instance = req.path;
      send_problem(res, std::move(p));
      close_after(req, res);
    };
    auto options = wire::parse_job_options(req.params);
    if (!options.ok()) return reject(wire::problem_from_error(options.error()));
    std::string type = lower(trim(req.get_header_value("Content-Type")));
    type = trim(type.substr(0, type.find(';')));
    if (type != "model/gltf-binary" && type != "model/gltf+json" && type != "application/octet-stream") {
      wire::Problem p;
      p.status = 415;
      p.code = "unsupported_media_type";
      p.detail =
          "send the model as model/gltf-binary, model/gltf+json or application/octet-stream (e.g. curl -H "
          "'Content-Type: model/gltf-binary' --data-binary @model.glb)";
      return reject(p);
    }
    const std::string key = req.get_header_value("Idempotency-Key");
    if (key.size() > kMaxIdempotencyKey ||
        std::any_of(key.begin(), key.end(), [](unsigned char c) { return c < 0x21 || c > 0x7e; })) {
      wire::Problem p;
      p.status = 400;
      p.code = "invalid_idempotency_key";
      p.detail = "Idempotency-Key must be 1 to 200 visible ASCII characters";
      return reject(p);
    }
    std::string hook;
    if (options_.test_hooks) hook = req.get_header_value("X-Pdemesh-Test-Hook");

    if (!key.empty()) {
      if (auto existing = jobs_.find_idempotent(owner, key)) {
        body_consumed = true;
        Sha256 sha;
        std::uint64_t total = 0;
        reader([&](const char* data, std::size_t len) {
          sha.update(data, len);
          total += len;
          return true;
        });
        return replay(req, res, *existing, owner, sha.hex_digest(), *options);
      }
    }
    if (!room_for(content_length(req))) return reject(storage_problem());
    if (!jobs_.try_reserve()) {
      wire::Problem p;
      p.status = 503;
      p.code = "queue_full";
      p.detail = "the job queue is full; retry later";
      if (auto why = jobs_.unavailable()) {
        p.code = why->code;
        p.detail = why->message;
      }
      p.retry_after = jobs_.retry_after_seconds();
      return reject(p);
    }
    UploadGate::Pass pass = uploads_.enter(content_length(req));
    if (!pass) {
      jobs_.release_reservation();
      return reject(busy_problem());
    }
    const std::string id = random_id();
    const std::string staging = jobs_.staging_dir(id);
    std::error_code ec;
    fs::create_directories(staging, ec);
    const std::string input_path = (fs::path(staging) / "input").string();
    const int fd = ec ? -1 : ::open(input_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    const bool no_room = ec ? (ec == std::errc::no_space_on_device || ec.value() == EDQUOT)
                            : fd < 0 && (errno == ENOSPC || errno == EDQUOT);
    auto fail = [&](wire::Problem p) {
      if (fd >= 0) ::close(fd);
      jobs_.discard_staging(id);
      jobs_.release_reservation();
      reject(std::move(p));
    };
    if (fd < 0) {
      if (no_room) return fail(storage_problem());
      wire::Problem p;
      p.status = 500;
      p.code = "job_store_failed";
      p.detail = "the upload could not be stored";
      return fail(p);
    }
    const double t_read = monotonic_seconds();
    Sha256 sha;
    std::uint64_t total = 0;
    bool write_failed = false;
    int write_errno = 0;
    bool too_large = false;
    body_consumed = true;
    const bool read_ok = reader([&](const char* data, std::size_t len) {
      total += len;
      if (total > options_.max_upload_bytes) {
        too_large = true;
        return false;
      }
      pass.received(total);
      sha.update(data, len);
      std::size_t off = 0;
      while (off < len) {
        const ssize_t n = ::write(fd, data + off, len - off);
        if (n < 0) {
          if (errno == EINTR) continue;
          write_failed = true;
          write_errno = errno;
          return false;
        }
        off += static_cast<std::size_t>(n);
      }
      return true;
    });
    jobs_.metrics().bytes_in += total;
    pass.finishing();
    if (too_large) {
      wire::Problem p;
      p.status = 413;
      p.code = "upload_too_large";
      p.detail = "the upload exceeds the limit of " + std::to_string(options_.max_upload_bytes) + " bytes";
      p.limit = options_.max_upload_bytes;
      return fail(p);
    }
    auto store_failed = [&] {
      if (write_errno == ENOSPC || write_errno == EDQUOT) return fail(storage_problem());
      wire::Problem p;
      p.status = 500;
      p.code = "job_store_failed";
      p.detail = "the upload could not be stored";
      return fail(p);
    };
    if (write_failed) return store_failed();
    if (!read_ok && request_cut_for_slowness()) {
      wire::Problem p;
      p.status = 408;
      p.code = "upload_too_slow";
      p.detail = "the upload arrived slower than the server's minimum transfer rate and was cut off";
      return fail(p);
    }
    if (!read_ok) {
      wire::Problem p;
      p.status = 400;
      p.code = "upload_incomplete";
      p.detail = "the request body ended before Content-Length bytes arrived";
      return fail(p);
    }
    const double t_validate = monotonic_seconds();
    // The upload is made durable while the validation child reads it from the page cache: the two
    // waits overlap instead of adding up (a 5 MB fsync is 40-60 ms here).
    std::thread syncer([&] {
      if (::fsync(fd) != 0) {
        write_failed = true;
        write_errno = errno;
      }
    });
    struct Join {
      std::thread& t;
      ~Join() {
        if (t.joinable()) t.join();  // also if the validation threw: the thread uses this frame
      }
    } join{syncer};
    auto info = jobs_.validate_upload(input_path, hook);
    syncer.join();
    const double t_commit = monotonic_seconds();
    if (write_failed) return store_failed();
    ::close(fd);
    if (!info.ok()) {
      jobs_.discard_staging(id);
      jobs_.release_reservation();
      wire::Problem p = wire::problem_from_error(info.error());
      if (p.status == 422) p.issues.push_back(info.error().message);
      if (p.status == 413) p.limit = options_.max_upload_bytes;
      return reject(p);
    }
    JobRecord r;
    r.id = id;
    r.options = *options;
    r.input_bytes = total;
    r.input_sha256 = sha.hex_digest();
    r.input_format = info->format;
    r.input_vertices = info->vertices;
    r.input_faces = info->faces;
    r.created_at_ms = now_ms();
    r.owner = owner;
    r.idempotency_key = key;
    r.test_hook = hook;
    const std::string digest = r.input_sha256;
    Status st = jobs_.commit(r);
    if (!st.ok()) {
      if (st.error().code == "idempotency_key_in_use") {
        if (auto existing = jobs_.find_idempotent(owner, key)) {
          return replay(req, res, *existing, owner, digest, *options);
        }
      }
      wire::Problem p = wire::problem_from_error(st.error());
      if (st.error().code == "store_unavailable") {
        // Nothing was accepted: the client may send the same upload again.
        p.status = 503;
        p.retry_after = jobs_.retry_after_seconds();
      }
      if (p.status == 507) p.retry_after = storage_problem().retry_after;
      return reject(p);
    }
    char timing[160];
    std::snprintf(timing, sizeof timing, "\"read_ms\":%.1f,\"validate_ms\":%.1f,\"commit_ms\":%.1f",
                  (t_validate - t_read) * 1e3, (t_commit - t_validate) * 1e3,
                  (monotonic_seconds() - t_commit) * 1e3);
    log_line("upload", "\"job\":" + json_string(id) + ",\"bytes\":" + std::to_string(total) + "," + timing);
    res.status = 202;
    res.set_header("Location", wire::job_path(id));
    res.set_header("Retry-After", std::to_string(kPollAfterSeconds));
    res.set_header("Cache-Control", "no-store");
    auto job = jobs_.get(id, owner);
    res.set_content(wire::job_public_json(job ? *job : r, {}, 0), "application/json");
  }

  // A repeated POST with a known Idempotency-Key: the original job if the request is the same,
  // an error if the key is reused for a different upload.
  void replay(const httplib::Request& req, httplib::Response& res, const std::string& id,
              const std::string& owner, const std::string& digest, const wire::JobOptions& o) {
    auto job = jobs_.get(id, owner);
    if (!job) return not_found(req, res);
    if (job->input_sha256 != digest || !(job->options == o)) {
      send_problem(res, 422, "idempotency_key_reused",
                   "this Idempotency-Key was used for a different upload or different options", req.path);
      return;
    }
    res.status = 200;
    res.set_header("Location", wire::job_path(id));
    res.set_header("Idempotent-Replayed", "true");
    send_json(res, 200, wire::job_public_json(*job, manifest_with_urls(*job), jobs_.expires_at_ms(*job)));
  }

  std::string etag_of(const std::string& path, const std::string& bytes) {
    std::lock_guard lock(etag_mutex_);
    const std::string key = path + "#" + std::to_string(bytes.size());
    auto it = etags_.find(key);
    if (it != etags_.end()) return it->second;
    if (etags_.size() > 4096) etags_.clear();
    const std::string tag = "\"" + sha256_hex(bytes).substr(0, 32) + "\"";
    etags_[key] = tag;
    return tag;
  }

  // GET /levels/{name}: a level by its number (3) or file name (level_3.glb), or one of the job's
  // texture files (texture_base_color.jpg), which the levels name by relative URI.
  void serve_level(const httplib::Request& req, httplib::Response& res, const JobRecord& job,
                   const httplib::Ranges& ranges) {
    const std::string name = req.matches[2];
    const std::optional<int> by_file = level_from_file_name(name, job.options.format());
    const bool digits =
        !name.empty() && name.size() <= 2 && name.find_first_not_of("0123456789") == std::string::npos;
    if (!by_file && !digits) return serve_texture(req, res, job, name, ranges);
    const int k = by_file ? *by_file : std::stoi(name);
    if (k > job.options.integer("levels")) {
      send_problem(res, 404, "level_not_found",
                   "levels of this job are 0 to " + std::to_string(job.options.integer("levels")), req.path);
      return;
    }
    auto path = jobs_.level_path(job, k);
    if (!path) {
      const bool pending = job.status == JobStatus::queued || job.status == JobStatus::running;
      send_problem(res, 404, pending ? "level_not_ready" : "level_not_available",
                   pending ? "this level is not finished yet; follow /events or poll the job"
                           : "the job did not produce this level (status: " +
                                 std::string(wire::to_string(job.status)) + ")",
                   req.path);
      return;
    }
    send_stored_file(req, res, ranges, *path, media_type(job.options.format()), "level_not_available",
                     "level");
  }

  void serve_texture(const httplib::Request& req, httplib::Response& res, const JobRecord& job,
                     const std::string& name, const httplib::Ranges& ranges) {
    // Never a path: the name must be a texture file name the job itself listed.
    auto path = jobs_.texture_path(job, name);
    if (!path) {
      const bool texture = is_texture_file_name(name);
      send_problem(res, 404, texture ? "texture_not_found" : "level_not_found",
                   texture ? "this job has no such texture (yet); the manifest lists its textures"
                           : "levels of this job are 0 to " + std::to_string(job.options.integer("levels")) +
                                 " (or level_<k>." + to_string(job.options.format()) +
                                 "); textures are named texture_<role>.png|jpg",
                   req.path);
      return;
    }
    send_stored_file(req, res, ranges, *path, texture_media_type(name), "texture_not_found", "texture");
  }

  // GET /stream: the progressive stream of all levels (core/stream.h), once the job has succeeded.
  void serve_stream(const httplib::Request& req, httplib::Response& res, const JobRecord& job,
                    const httplib::Ranges& ranges) {
    auto path = jobs_.stream_path(job);
    if (!path) {
      const bool pending = job.status == JobStatus::queued || job.status == JobStatus::running;
      send_problem(res, 404, pending ? "stream_not_ready" : "stream_not_available",
                   pending
                       ? "the stream is written when the job has succeeded; follow /events or poll the job"
                       : "the job has no stream (status: " + std::string(wire::to_string(job.status)) + ")",
                   req.path);
      return;
    }
    send_stored_file(req, res, ranges, *path, kStreamMediaType, "stream_not_available", "stream");
  }

  // GET /input: the upload as stored, with the media type of the format the reader found.
  void serve_input(const httplib::Request& req, httplib::Response& res, const JobRecord& job,
                   const httplib::Ranges& ranges) {
    auto path = jobs_.input_path(job);
    if (!path) {
      send_problem(res, 404, "input_not_available", "the job's upload is no longer stored", req.path);
      return;
    }
    send_stored_file(req, res, ranges, *path, wire::input_media_type(job.input_format), "input_not_available",
                     "upload");
  }

  // cpp-httplib cuts any answer to the requested byte range, a problem+json too, so routes that
  // serve files take the ranges out of the request first (Request is not const underneath) and
  // put them back only when the file itself is sent.
  static httplib::Ranges take_ranges(const httplib::Request& req) {
    httplib::Ranges ranges = req.ranges;
    const_cast<httplib::Request&>(req).ranges.clear();
    return ranges;
  }

  // An immutable file of the job store: strong ETag, If-None-Match -> 304, one byte range -> 206,
  // cached for a year.
  void send_stored_file(const httplib::Request& req, httplib::Response& res, const httplib::Ranges& ranges,
                        const std::string& path, const char* content_type, const char* gone_code,
                        const std::string& what) {
    auto bytes = read_file(path);
    if (!bytes) {
      send_problem(res, 404, gone_code, "the " + what + " is no longer available", req.path);
      return;
    }
    const std::string etag = etag_of(path, *bytes);
    res.set_header("ETag", etag);
    res.set_header("Accept-Ranges", "bytes");
    res.set_header("Cache-Control", options_.token_digests.empty() ? "public, max-age=31536000, immutable"
                                                                   : "private, max-age=31536000, immutable");
    const std::string inm = req.get_header_value("If-None-Match");
    if (!inm.empty()) {
      std::stringstream ss(inm);
      std::string tag;
      while (std::getline(ss, tag, ',')) {
        tag = trim(tag);
        if (tag.rfind("W/", 0) == 0) tag = tag.substr(2);
        if (tag == etag || tag == "*") {
          res.status = 304;
          return;
        }
      }
    }
    const auto size = static_cast<ssize_t>(bytes->size());
    std::uint64_t sent = bytes->size();
    if (!ranges.empty()) {
      if (ranges.size() > 1) {
        send_problem(res, 416, "range_not_satisfiable", "only a single byte range is supported", req.path);
        res.set_header("Content-Range", "bytes */" + std::to_string(size));
        return;
      }
      const auto [first, last] = ranges[0];
      const bool bad =
          (first >= 0 && (first >= size || (last >= 0 && last < first))) || (first < 0 && last <= 0);
      if (bad) {
        send_problem(res, 416, "range_not_satisfiable",
                     "the range lies outside the " + std::to_string(size) + "-byte " + what, req.path);
        res.set_header("Content-Range", "bytes */" + std::to_string(size));
        return;
      }
      const ssize_t a = first >= 0 ? first : std::max<ssize_t>(0, size - last);
      const ssize_t b = first >= 0 ? (last >= 0 ? std::min(last, size - 1) : size - 1) : size - 1;
      sent = static_cast<std::uint64_t>(b - a + 1);
    }
    jobs_.metrics().bytes_out += sent;
    // Status left unset: cpp-httplib answers 206 with Content-Range itself when Range is present.
    const_cast<httplib::Request&>(req).ranges = ranges;
    res.set_content(std::move(*bytes), content_type);
  }

  struct SseState {
    std::string id;
    std::string owner;
    bool started = false;
    bool finished = false;
    std::string status;
    std::string stage;
    double progress = -1;
    std::size_t levels_sent = 0;
    std::uint64_t version = 0;
    double last_write = 0;
  };

  static bool sse_write(httplib::DataSink& sink, const std::string& event, const std::string& data,
                        const std::string& event_id = {}) {
    const std::string msg =
        (event_id.empty() ? "" : "id: " + event_id + "\n") + "event: " + event + "\ndata: " + data + "\n\n";
    return sink.write(msg.data(), msg.size());
  }

  // Resuming: a level_ready event's id is the number of levels announced up to and including it,
  // a position in the job record's level list rather than a per-connection counter, so every node
  // of a cluster (which all read the same record) gives the same event the same id. A client that
  // reconnects with Last-Event-ID (EventSource does so by itself), to this node or another, gets
  // the levels it has not seen, none twice; status and progress are state and are sent afresh.
  static std::size_t levels_seen(const httplib::Request& req) {
    const std::string last = trim(req.get_header_value("Last-Event-ID"));
    if (last.empty() || last.size() > 4 || last.find_first_not_of("0123456789") != std::string::npos)
      return 0;
    return static_cast<std::size_t>(std::stoul(last));
  }

  void serve_events(const httplib::Request& req, httplib::Response& res, const JobRecord& first) {
    auto st = std::make_shared<SseState>();
    st->id = first.id;
    st->owner = first.owner;
    st->levels_sent = levels_seen(req);
    res.set_header("Cache-Control", "no-store");
    res.set_header("X-Accel-Buffering", "no");
    res.set_chunked_content_provider("text/event-stream", [this, st](std::size_t, httplib::DataSink& sink) {
      if (st->finished) {
        sink.done();
        return true;
      }
      if (st->started)
        st->version = jobs_.wait_change(st->version, 1.0);
      else
        st->version = jobs_.version();
      if (jobs_.stopping()) {
        // Shutdown: the stream ends (EventSource clients reconnect after `retry`), or the pool
        // thread holding it would keep the server from exiting.
        sink.done();
        return true;
      }
      auto job = jobs_.get(st->id, st->owner);
      const double now = monotonic_seconds();
      if (!st->started) {
        st->started = true;
        const std::string retry = "retry: 2000\n\n";
        if (!sink.write(retry.data(), retry.size())) return false;
      }
      if (!job && jobs_.unavailable()) {
        // The store is away for a moment (Redis restarting): the stream waits for it.
        if (now - st->last_write > kSseKeepAliveSeconds) {
          st->last_write = now;
          const std::string ping = ": keep-alive\n\n";
          if (!sink.write(ping.data(), ping.size())) return false;
        }
        return true;
      }
      if (!job) {
        wire::Problem p;
        p.status = 404;
        p.code = "job_not_found";
        p.detail = "the job was deleted or expired";
        p.instance = wire::job_path(st->id);
        st->finished = true;
        if (!sse_write(sink, "error", wire::problem_json(p))) return false;
        sink.done();
        return true;
      }
      bool wrote = false;
      const std::string status = wire::to_string(job->status);
      if (status != st->status) {
        st->status = status;
        wrote = true;
        if (!sse_write(
                sink, "status",
                json{{"id", job->id}, {"status", status}, {"stage", job->stage}, {"progress", job->progress}}
                    .dump()))
          return false;
      }
      if (job->stage != st->stage || job->progress != st->progress) {
        st->stage = job->stage;
        st->progress = job->progress;
        if (job->status == JobStatus::running) {
          wrote = true;
          if (!sse_write(sink, "progress", json{{"stage", job->stage}, {"percent", job->progress}}.dump()))
            return false;
        }
      }
      while (st->levels_sent < job->levels.size()) {
        const auto& l = job->levels[st->levels_sent++];
        wrote = true;
        if (!sse_write(sink, "level_ready",
                       json{{"level", l.level},
                            {"url", wire::level_url(job->id, l.level)},
                            {"file", level_file_name(l.level, job->options.format())},
                            {"bytes", l.bytes},
                            {"vertices", l.vertices},
                            {"faces", l.faces}}
                           .dump(),
                       std::to_string(st->levels_sent)))
          return false;
      }
      if (wire::is_terminal(job->status)) {
        st->finished = true;
        const bool ok =
            job->status == JobStatus::succeeded
                ? sse_write(sink, "done",
                            wire::job_public_json(*job, manifest_with_urls(*job), jobs_.expires_at_ms(*job)))
                : sse_write(sink, "error",
                            wire::problem_json(wire::problem_from_error(
                                job->error.value_or(
                                    make_error(ErrorKind::internal, "job_failed", "the job failed")),
                                wire::job_path(job->id))));
        if (!ok) return false;
        sink.done();
        return true;
      }
      if (wrote) {
        st->last_write = now;
      } else if (now - st->last_write > kSseKeepAliveSeconds) {
        st->last_write = now;
        const std::string ping = ": keep-alive\n\n";
        if (!sink.write(ping.data(), ping.size())) return false;
      }
      return true;
    });
  }

  void metrics(httplib::Response& res) {
    const auto s = jobs_.snapshot();
    auto& m = jobs_.metrics();
    std::ostringstream o;
    o << "# HELP pdemesh_jobs Jobs in the store by status.\n# TYPE pdemesh_jobs gauge\n";
    for (const auto& [status, n] : s.jobs_by_status)
      o << "pdemesh_jobs{status=\"" << status << "\"} " << n << "\n";
    o << "# HELP pdemesh_queue_depth Jobs waiting for a worker.\n# TYPE pdemesh_queue_depth gauge\n"
      << "pdemesh_queue_depth " << s.queue_depth << "\n";
    o << "# HELP pdemesh_queue_capacity Maximum queued jobs.\n# TYPE pdemesh_queue_capacity gauge\n"
      << "pdemesh_queue_capacity " << jobs_.options().queue_size << "\n";
    o << "# HELP pdemesh_uploads_in_progress Uploads holding a queue slot while they are read and "
         "validated.\n"
      << "# TYPE pdemesh_uploads_in_progress gauge\npdemesh_uploads_in_progress " << s.reserved << "\n";
    o << "# HELP pdemesh_workers_busy Worker processes running a job.\n# TYPE pdemesh_workers_busy gauge\n"
      << "pdemesh_workers_busy " << s.busy_workers << "\n";
    o << "# HELP pdemesh_workers Configured workers.\n# TYPE pdemesh_workers gauge\npdemesh_workers "
      << jobs_.options().workers << "\n";
    auto counter = [&](const char* name, const char* help, std::uint64_t v) {
      o << "# HELP " << name << " " << help << "\n# TYPE " << name << " counter\n"
        << name << " " << v << "\n";
    };
    counter("pdemesh_jobs_created_total", "Jobs accepted.", m.jobs_created.load());
    counter("pdemesh_uploads_rejected_total", "Uploads refused with an error.", m.uploads_rejected.load());
    counter("pdemesh_worker_crashes_total", "Worker processes that died from a signal.",
            m.worker_crashes.load());
    counter("pdemesh_worker_timeouts_total", "Jobs stopped by the wall-clock limit.",
            m.worker_timeouts.load());
    counter("pdemesh_bytes_received_total", "Upload bytes received.", m.bytes_in.load());
    counter("pdemesh_bytes_sent_total", "Level, texture and upload bytes sent.", m.bytes_out.load());
    o << "# HELP pdemesh_stage_seconds Time spent per pipeline stage, as seen by the server.\n"
      << "# TYPE pdemesh_stage_seconds summary\n";
    for (const auto& [stage, acc] : s.stage_seconds) {
      o << "pdemesh_stage_seconds_sum{stage=\"" << stage << "\"} " << acc.first << "\n"
        << "pdemesh_stage_seconds_count{stage=\"" << stage << "\"} " << acc.second << "\n";
    }
    o << "# HELP pdemesh_job_run_seconds Wall time of successful worker runs.\n# TYPE "
         "pdemesh_job_run_seconds summary\n"
      << "pdemesh_job_run_seconds_sum " << s.run_seconds_sum << "\npdemesh_job_run_seconds_count " << s.runs
      << "\n";
    o << "# HELP pdemesh_job_pipeline_seconds Time inside run_pipeline of successful runs.\n"
      << "# TYPE pdemesh_job_pipeline_seconds summary\n"
      << "pdemesh_job_pipeline_seconds_sum " << s.pipeline_seconds_sum
      << "\npdemesh_job_pipeline_seconds_count " << s.runs << "\n";
    o << "# HELP pdemesh_http_requests_total HTTP responses by status code.\n# TYPE "
         "pdemesh_http_requests_total counter\n";
    {
      std::lock_guard lock(http_mutex_);
      for (const auto& [code, n] : http_requests_)
        o << "pdemesh_http_requests_total{code=\"" << code << "\"} " << n << "\n";
    }
    res.set_header("Cache-Control", "no-store");
    res.set_content(o.str(), "text/plain; version=0.0.4");
  }

  JobService& jobs_;
  ApiOptions options_;
  UploadGate uploads_;
  DrainPace drains_{kDrainBytesPerSecond};
  std::mutex etag_mutex_;
  std::map<std::string, std::string> etags_;
  std::mutex http_mutex_;
  std::map<int, std::uint64_t> http_requests_;
};

}  // namespace

void install_api(httplib::Server& server, JobService& jobs, const ApiOptions& options) {
  // The Api lives as long as the process: handlers capture it.
  static std::unique_ptr<Api> api;
  api = std::make_unique<Api>(jobs, options);
  api->install(server);
}

}  // namespace pdemesh::server
