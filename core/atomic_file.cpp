#include "core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <filesystem>

namespace pdemesh {
namespace {

Error write_error(int err, const std::string& path, const char* what) {
  const std::string name = std::filesystem::path(path).filename().string();
  if (err == ENOSPC || err == EDQUOT) {
    return make_error(ErrorKind::internal, "disk_full",
                      std::string("no space left to ") + what + " an output file (" + name + ")");
  }
  return make_error(ErrorKind::internal, "output_write_failed",
                    std::string("cannot ") + what + " an output file (" + name + ")");
}

// A temporary name no other writer of the same path can pick at the same time: the process id
// tells processes apart (the server's workers write into shared folders) and the counter threads.
std::string temporary_name(const std::string& path) {
  static std::atomic<unsigned long> counter{0};
  return path + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter.fetch_add(1));
}

}  // namespace

Status sync_directory(const std::string& dir) {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return write_error(errno, dir, "sync the folder of");
  const bool ok = ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  if (!ok) return write_error(err, dir, "sync the folder of");
  return Status::success();
}

Status write_file_atomic(const std::string& path, std::string_view data) {
  const std::string tmp = temporary_name(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return write_error(errno, path, "create");
  const char* p = data.data();
  std::size_t left = data.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      return write_error(err, path, "write");
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  // fsync before rename: after a crash the new name must never point at unwritten blocks.
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    return write_error(err, path, "flush");
  }
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    return write_error(err, path, "flush");
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    return write_error(err, path, "move into place");
  }
  return sync_directory(std::filesystem::path(path).parent_path().string());
}

}  // namespace pdemesh
