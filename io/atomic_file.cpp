#include "io/atomic_file.h"

#include <unistd.h>

#include <fstream>
#include <system_error>

#include "kernels/error.h"

namespace decant::io {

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
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) fail("cannot rename '", tmp.string(), "' to '", path.string(), "': ", ec.message());
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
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
