#include "server/redis_client.h"

#include <hiredis.h>
#include <openssl/evp.h>
#include <sys/time.h>

#include <atomic>
#include <cmath>

namespace pdemesh::server {
namespace {

std::atomic<std::uint64_t> g_round_trips{0};

Error unavailable(const std::string& what) {
  return make_error(ErrorKind::internal, kStoreUnavailable, "the job store (Redis) is unreachable: " + what);
}

RedisValue convert(const redisReply* r) {
  RedisValue v;
  switch (r->type) {
    case REDIS_REPLY_INTEGER:
      v.type = RedisValue::Type::integer;
      v.integer = r->integer;
      break;
    case REDIS_REPLY_STRING:
    case REDIS_REPLY_STATUS:
      v.type = r->type == REDIS_REPLY_STRING ? RedisValue::Type::string : RedisValue::Type::status;
      v.str.assign(r->str, r->len);
      break;
    case REDIS_REPLY_ARRAY:
      v.type = RedisValue::Type::array;
      for (std::size_t i = 0; i < r->elements; ++i) v.elements.push_back(convert(r->element[i]));
      break;
    default: break;
  }
  return v;
}

// An error reply: LOADING (a restarted Redis reading its append-only file) and the replica/busy
// states are transient, like a lost connection; anything else is a bug of ours.
Error reply_error(const redisReply* r) {
  const std::string text(r->str, r->len);
  if (text.rfind("LOADING", 0) == 0 || text.rfind("BUSY", 0) == 0 || text.rfind("TRYAGAIN", 0) == 0 ||
      text.rfind("MASTERDOWN", 0) == 0) {
    return unavailable("it is not ready (" + text.substr(0, text.find(' ')) + ")");
  }
  return make_error(ErrorKind::internal, "redis_error",
                    "the job store refused a command: " + text.substr(0, 200));
}

timeval to_timeval(double seconds) {
  timeval tv{};
  tv.tv_sec = static_cast<time_t>(seconds);
  tv.tv_usec = static_cast<suseconds_t>((seconds - std::floor(seconds)) * 1e6);
  return tv;
}

}  // namespace

bool is_unavailable(const Error& error) { return error.code == kStoreUnavailable; }

std::uint64_t redis_round_trips() { return g_round_trips.load(); }

Result<RedisEndpoint> parse_redis_url(const std::string& url) {
  const Error bad =
      make_error(ErrorKind::invalid_option, "bad_redis_url", "--redis needs redis://HOST:PORT[/DB]");
  const std::string scheme = "redis://";
  if (url.rfind(scheme, 0) != 0) return bad;
  std::string rest = url.substr(scheme.size());
  RedisEndpoint ep;
  const auto slash = rest.find('/');
  if (slash != std::string::npos) {
    const std::string db = rest.substr(slash + 1);
    if (db.empty() || db.size() > 2 || db.find_first_not_of("0123456789") != std::string::npos) return bad;
    ep.db = std::stoi(db);
    rest = rest.substr(0, slash);
  }
  if (rest.find('@') != std::string::npos) return bad;  // credentials belong in a file, not argv
  const auto colon = rest.rfind(':');
  ep.host = rest.substr(0, colon);
  if (colon != std::string::npos) {
    const std::string port = rest.substr(colon + 1);
    if (port.empty() || port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos)
      return bad;
    ep.port = std::stoi(port);
    if (ep.port < 1 || ep.port > 65535) return bad;
  }
  if (ep.host.empty()) return bad;
  return ep;
}

RedisScript::RedisScript(std::string text) : source(std::move(text)) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(source.data(), source.size(), md, &len, EVP_sha1(), nullptr);
  static const char* hex = "0123456789abcdef";
  for (unsigned int i = 0; i < len; ++i) {
    sha1 += hex[md[i] >> 4];
    sha1 += hex[md[i] & 15];
  }
}

RedisClient::RedisClient(RedisEndpoint endpoint, double timeout_seconds)
    : endpoint_(std::move(endpoint)), timeout_seconds_(timeout_seconds) {}

RedisClient::~RedisClient() { drop(); }

void RedisClient::drop() {
  if (context_) redisFree(static_cast<redisContext*>(context_));
  context_ = nullptr;
}

Status RedisClient::connect() {
  drop();
  redisContext* c =
      redisConnectWithTimeout(endpoint_.host.c_str(), endpoint_.port, to_timeval(timeout_seconds_));
  if (!c || c->err) {
    const std::string why = c ? c->errstr : "no memory";
    if (c) redisFree(c);
    return unavailable(why);
  }
  redisSetTimeout(c, to_timeval(timeout_seconds_));
  redisEnableKeepAlive(c);
  context_ = c;
  if (endpoint_.db != 0) {
    auto r = once({"SELECT", std::to_string(endpoint_.db)});
    if (!r) {
      drop();
      return r.error();
    }
  }
  return Status::success();
}

Result<RedisValue> RedisClient::once(const std::vector<std::string>& args) {
  if (!context_) {
    if (auto st = connect(); !st.ok()) return st.error();
  }
  auto* c = static_cast<redisContext*>(context_);
  std::vector<const char*> argv;
  std::vector<size_t> lens;
  for (const auto& a : args) {
    argv.push_back(a.data());
    lens.push_back(a.size());
  }
  ++g_round_trips;
  auto* r =
      static_cast<redisReply*>(redisCommandArgv(c, static_cast<int>(argv.size()), argv.data(), lens.data()));
  if (!r) {
    const std::string why = c->errstr;
    drop();
    return unavailable(why);
  }
  Result<RedisValue> out = r->type == REDIS_REPLY_ERROR ? Result<RedisValue>(reply_error(r)) : convert(r);
  freeReplyObject(r);
  return out;
}

Result<RedisValue> RedisClient::command(const std::vector<std::string>& args, bool retry) {
  const bool had_connection = context_ != nullptr;
  auto r = once(args);
  if (!r && retry && had_connection && is_unavailable(r.error()) && !context_) r = once(args);
  return r;
}

Result<std::vector<RedisValue>> RedisClient::pipeline(const std::vector<std::vector<std::string>>& commands,
                                                      bool retry) {
  for (int attempt = 0; attempt < 2; ++attempt) {
    const bool had_connection = context_ != nullptr;
    if (!context_) {
      if (auto st = connect(); !st.ok()) return st.error();
    }
    auto* c = static_cast<redisContext*>(context_);
    for (const auto& args : commands) {
      std::vector<const char*> argv;
      std::vector<size_t> lens;
      for (const auto& a : args) {
        argv.push_back(a.data());
        lens.push_back(a.size());
      }
      redisAppendCommandArgv(c, static_cast<int>(argv.size()), argv.data(), lens.data());
    }
    ++g_round_trips;
    std::vector<RedisValue> out;
    std::optional<Error> error;
    bool transport = false;
    for (std::size_t i = 0; i < commands.size(); ++i) {
      void* raw = nullptr;
      if (redisGetReply(c, &raw) != REDIS_OK || !raw) {
        error = unavailable(c->errstr);
        transport = true;
        break;
      }
      auto* r = static_cast<redisReply*>(raw);
      if (r->type == REDIS_REPLY_ERROR && !error) error = reply_error(r);
      out.push_back(convert(r));
      freeReplyObject(r);
    }
    if (transport) {
      drop();
      if (retry && had_connection && attempt == 0) continue;
    }
    if (error) return *error;
    return out;
  }
  return unavailable("no answer");
}

Result<RedisValue> RedisClient::eval(const RedisScript& script, const std::vector<std::string>& keys,
                                     const std::vector<std::string>& args, bool retry) {
  std::vector<std::string> cmd = {"EVALSHA", script.sha1, std::to_string(keys.size())};
  cmd.insert(cmd.end(), keys.begin(), keys.end());
  cmd.insert(cmd.end(), args.begin(), args.end());
  auto r = command(cmd, retry);
  if (!r && r.error().code == "redis_error" && r.error().message.find("NOSCRIPT") != std::string::npos) {
    // Nothing ran: safe to send the source.
    cmd[0] = "EVAL";
    cmd[1] = script.source;
    r = command(cmd, retry);
  }
  return r;
}

RedisPool::RedisPool(RedisEndpoint endpoint, double timeout_seconds, std::size_t max_idle)
    : endpoint_(std::move(endpoint)), timeout_seconds_(timeout_seconds), max_idle_(max_idle) {}

RedisPool::~RedisPool() = default;

std::unique_ptr<RedisClient> RedisPool::make() const {
  return std::make_unique<RedisClient>(endpoint_, timeout_seconds_);
}

RedisPool::Lease RedisPool::take() {
  std::unique_ptr<RedisClient> c;
  {
    std::lock_guard lock(mutex_);
    if (!idle_.empty()) {
      c = std::move(idle_.back());
      idle_.pop_back();
    }
  }
  if (!c) c = make();
  return Lease(*this, std::move(c));
}

void RedisPool::give_back(std::unique_ptr<RedisClient> client) {
  std::lock_guard lock(mutex_);
  if (idle_.size() < max_idle_) idle_.push_back(std::move(client));
}

}  // namespace pdemesh::server
