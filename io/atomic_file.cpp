#include "io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <system_error>

#include "kernels/error.h"

namespace decant::io {

namespace {

// fsync(2) on a fresh descriptor of `p`: Linux flushes the file's pages whichever
// descriptor asks. `flags` O_WRONLY for the file, O_RDONLY | O_DIRECTORY for its folder.
void sync_path(const std::filesystem::path& p, int flags, const char* what) {
  const int fd = ::open(p.c_str(), flags | O_CLOEXEC);
  if (fd < 0) fail("cannot open ", what, " '", p.string(), "' to sync it: ", std::strerror(errno));
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  // EINVAL: a file system without fsync (e.g. some FUSE or special mounts); nothing to do.
  if (rc != 0 && err != EINVAL) fail("fsync of ", what, " '", p.string(), "' failed: ", std::strerror(err));
}

}  // namespace

void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(std::ostream&)>& write) {
  namespace fs = std::filesystem;
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid());
  try {
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      if (!out) fail("cannot open '", tmp.string(), "' for writing");
      write(out);
      out.flush();
      if (!out) fail("write to '", tmp.string(), "' failed (disk full?)");
    }
    // The data reaches the disk before the name does: without this fsync a power cut after
    // the rename may leave `path` empty or short on ext4/xfs (the rename is journalled, the
    // data may not be). The folder's fsync then makes the rename itself durable.
    sync_path(tmp, O_WRONLY, "file");
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) fail("cannot rename '", tmp.string(), "' to '", path.string(), "': ", ec.message());
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  sync_path(parent, O_RDONLY | O_DIRECTORY, "folder");
}

void write_text_atomically(const std::filesystem::path& path, std::string_view text) {
  write_file_atomically(path, [&](std::ostream& os) { os.write(text.data(), text.size()); });
}

void ensure_directory(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (!std::filesystem::is_directory(dir))
    fail("output directory '", dir.string(), "' cannot be created",
         ec ? ": " + ec.message() : std::string(" (a file of that name exists?)"));
}

}  // namespace decant::io
