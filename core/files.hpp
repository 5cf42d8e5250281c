// Durable replacement of output files. Every file drumseg writes that a user
// or a restart relies on (checkpoint, snapshots, frames, summary, resolved
// configuration) is written under a temporary name and then moved over the
// old one with commit_file: the data reach the disk before the rename and the
// rename before commit_file returns, so neither a crash of the program nor a
// power cut or node failure can leave a truncated file under the real name.
#pragma once

#include <string>

namespace drumseg {

// fsync(tmp), rename(tmp, path), fsync(the folder of path). Throws RunError
// naming the file when any of them fails (tmp is then left in place).
void commit_file(const std::string& tmp, const std::string& path);

}  // namespace drumseg
