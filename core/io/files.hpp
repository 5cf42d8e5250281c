// Durable replacement of output files. Every file drumseg writes that a user
// or a restart relies on (checkpoint, snapshots, frames, summary, resolved
// configuration) is written under a temporary name and then moved over the
// old one with commit_file: the data reach the disk before the rename and the
// rename before commit_file returns, so neither a crash of the program nor a
// power cut or node failure can leave a truncated file under the real name.
#pragma once

#include <cstdio>
#include <string>

namespace drumseg {

// fsync(tmp), rename(tmp, path), fsync(the folder of path). Throws RunError
// naming the file when one of them fails: tmp is left in place when the sync
// or the rename fails; when only the folder sync fails the file is already
// renamed (whole), but the rename itself may not survive a power cut.
void commit_file(const std::string& tmp, const std::string& path);

// An exclusive flock on DIR/NAME, held until the process ends (the kernel
// drops it then, also on SIGKILL), with the pid written into the file. When
// another process holds it: InputError(option, dir, "<who> (pid N) is
// working in it now; <advice>"), PID in `advice` replaced by the pid.
void lock_folder(const std::string& dir, const std::string& name, const std::string& option,
                 const std::string& who, const std::string& advice);
// The words of that message after "<who> (pid N)", by which a batch tells a
// case refused for a lock from a failed one.
inline constexpr const char* kFolderBusy = " is working in it now; ";

// fflush and fsync of an open stream (the rows of a CSV log on disk before a
// checkpoint that counts them is committed). Throws RunError naming `name`.
void sync_stream(std::FILE* f, const std::string& name);

}  // namespace drumseg
