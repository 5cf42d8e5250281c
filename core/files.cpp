#include "files.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "error.hpp"

namespace drumseg {

namespace {

// fsync of a file or folder opened read-only (POSIX allows it for both).
void sync_path(const std::string& path, bool folder) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | (folder ? O_DIRECTORY : 0));
  if (fd < 0) throw RunError("cannot open " + path + " to sync it: " + std::strerror(errno));
  int rc;
  do {
    rc = ::fsync(fd);
  } while (rc != 0 && errno == EINTR);
  const int err = errno;
  ::close(fd);
  // Some file systems cannot sync a folder (EINVAL): that is no error of the
  // data written.
  if (rc != 0 && !(folder && (err == EINVAL || err == ENOTSUP)))
    throw RunError("cannot sync " + path + " to disk: " + std::strerror(err));
}

}  // namespace

void commit_file(const std::string& tmp, const std::string& path) {
  sync_path(tmp, false);
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw RunError("cannot rename " + tmp + " to " + path + ": " + ec.message());
  std::string folder = std::filesystem::path(path).parent_path().string();
  sync_path(folder.empty() ? "." : folder, true);
}

void sync_stream(std::FILE* f, const std::string& name) {
  if (std::fflush(f) != 0) throw RunError("cannot write " + name + ": " + std::strerror(errno));
  int rc;
  do {
    rc = ::fsync(fileno(f));
  } while (rc != 0 && errno == EINTR);
  if (rc != 0 && errno != EINVAL)
    throw RunError("cannot sync " + name + " to disk: " + std::strerror(errno));
}

}  // namespace drumseg
