// Durable whole-file writes: the one helper behind OUTDIR (core/output_dir.cpp) and the server's
// job store (server/jobs.cpp, server/worker.cpp).
//
// A file is written to a temporary name in its own folder, fsync'ed, renamed into place and the
// folder fsync'ed, so after kill -9 or a power cut the path holds the old content or the new one,
// never half of it, and never a name that points at unwritten blocks.
#pragma once

#include <string>
#include <string_view>

#include "core/status.h"

namespace pdemesh {

// Errors (kind internal): "disk_full" when the file system is out of space or quota (ENOSPC,
// EDQUOT: the caller can tell the user it is not their input), "output_write_failed" otherwise.
// The message names the file by its name only, never by its folder.
Status write_file_atomic(const std::string& path, std::string_view data);

// fsync of a folder, so that renames and new entries in it survive a crash.
Status sync_directory(const std::string& dir);

}  // namespace pdemesh
