// A thin synchronous Redis client over hiredis (server/redis_jobs.cpp is its only user): one
// connection per RedisClient, reconnecting on the next call after any transport failure, with
// connect and command timeouts, and one error channel: Result<RedisValue>, where a failure is
//   store_unavailable  Redis cannot be reached, timed out, or is loading its data (retry later), or
//   redis_error        Redis answered with an error (a bug on our side, never retried).
// hiredis stays inside redis_client.cpp; a RedisClient is not thread-safe (RedisPool hands them out).
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/status.h"

namespace pdemesh::server {

struct RedisEndpoint {
  std::string host = "127.0.0.1";
  int port = 6379;
  int db = 0;
};
// redis://HOST:PORT[/DB] (PORT defaults to 6379, DB to 0); no credentials in the URL.
Result<RedisEndpoint> parse_redis_url(const std::string& url);

struct RedisValue {
  enum class Type { nil, integer, string, array, status };
  Type type = Type::nil;
  long long integer = 0;
  std::string str;  // string and status replies
  std::vector<RedisValue> elements;
  bool is_nil() const { return type == Type::nil; }
};

// A Lua script run by EVALSHA (its SHA-1 computed here), falling back to EVAL when the server does
// not know it yet (a fresh or restarted Redis).
struct RedisScript {
  explicit RedisScript(std::string source);
  std::string source;
  std::string sha1;
};

class RedisClient {
 public:
  RedisClient(RedisEndpoint endpoint, double timeout_seconds);
  ~RedisClient();
  RedisClient(const RedisClient&) = delete;
  RedisClient& operator=(const RedisClient&) = delete;

  // `retry`: the command may run twice (reads, or writes that are idempotent): a connection that
  // turns out dead when used (Redis restarted while it sat idle) is replaced and the command sent
  // again once. Writes whose repetition would matter pass false and handle an unknown outcome.
  Result<RedisValue> command(const std::vector<std::string>& args, bool retry = true);
  // Several commands in one round trip; the first error reply or transport failure is the answer.
  Result<std::vector<RedisValue>> pipeline(const std::vector<std::vector<std::string>>& commands,
                                           bool retry = true);
  Result<RedisValue> eval(const RedisScript& script, const std::vector<std::string>& keys,
                          const std::vector<std::string>& args, bool retry = false);

 private:
  Status connect();
  void drop();
  Result<RedisValue> once(const std::vector<std::string>& args);

  RedisEndpoint endpoint_;
  double timeout_seconds_;
  void* context_ = nullptr;  // redisContext*
};

// Connections for threads that each need one for a moment (HTTP handlers): one is taken, used and
// given back; at most `max_idle` are kept open.
class RedisPool {
 public:
  RedisPool(RedisEndpoint endpoint, double timeout_seconds, std::size_t max_idle);
  ~RedisPool();

  class Lease {
   public:
    Lease(RedisPool& pool, std::unique_ptr<RedisClient> client) : pool_(pool), client_(std::move(client)) {}
    ~Lease() { pool_.give_back(std::move(client_)); }
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    RedisClient* operator->() { return client_.get(); }
    RedisClient& operator*() { return *client_; }

   private:
    RedisPool& pool_;
    std::unique_ptr<RedisClient> client_;
  };
  Lease take();
  std::unique_ptr<RedisClient> make() const;  // a connection of one's own (blocking reads)

 private:
  void give_back(std::unique_ptr<RedisClient> client);
  RedisEndpoint endpoint_;
  double timeout_seconds_;
  std::size_t max_idle_;
  mutable std::mutex mutex_;
  std::vector<std::unique_ptr<RedisClient>> idle_;
};

// Round trips to Redis by every client of this process since it started (a pipeline is one): the
// figure the benchmark reads from the node's last log line.
std::uint64_t redis_round_trips();

// Error codes of the channel.
inline constexpr const char* kStoreUnavailable = "store_unavailable";
bool is_unavailable(const Error& error);

}  // namespace pdemesh::server
