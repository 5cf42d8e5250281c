#include "files.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "error.hpp"

namespace drumseg {

namespace {

// fsync, retried when a signal interrupts it; 0 or the errno of the failure.
int fsync_fd(int fd) {
  while (::fsync(fd) != 0)
    if (errno != EINTR) return errno;
  return 0;
}

// fsync of a file or folder opened read-only (POSIX allows it for both).
void sync_path(const std::string& path, bool folder) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | (folder ? O_DIRECTORY : 0));
  if (fd < 0) throw RunError("cannot open " + path + " to sync it: " + std::strerror(errno));
  const int err = fsync_fd(fd);
  ::close(fd);
  // Some file systems cannot sync a folder (EINVAL): that is no error of the
  // data written.
  if (err != 0 && !(folder && (err == EINVAL || err == ENOTSUP)))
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

void lock_folder(const std::string& dir, const std::string& name, const std::string& option,
                 const std::string& who, const std::string& advice) {
  const std::string path = dir + "/" + name;
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw InputError(option, dir, "cannot create " + path + ": " + std::strerror(errno));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    std::string pid;
    char buf[32];
    const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
    for (ssize_t k = 0; k < n && buf[k] >= '0' && buf[k] <= '9'; ++k) pid += buf[k];
    ::close(fd);
    std::string a = advice;
    const auto at = a.find("PID");
    if (at != std::string::npos) a.replace(at, 3, pid.empty() ? "its pid" : pid);
    throw InputError(option, dir,
                     who + (pid.empty() ? std::string() : " (pid " + pid + ")") +
                         kFolderBusy + a);
  }
  const std::string me = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, me.data(), me.size(), 0) < 0) {
    // the pid is for messages only; the lock holds without it
  }
  // fd stays open, and locked, until the process ends.
}

void sync_stream(std::FILE* f, const std::string& name) {
  if (std::fflush(f) != 0) throw RunError("cannot write " + name + ": " + std::strerror(errno));
  const int err = fsync_fd(fileno(f));
  if (err != 0 && err != EINVAL)
    throw RunError("cannot sync " + name + " to disk: " + std::strerror(err));
}

}  // namespace drumseg
