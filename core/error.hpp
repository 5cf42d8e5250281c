// The two error types of drumseg. InputError: the user's input is wrong (exit
// status 2); it names the file, the key, the offending value and what is
// allowed. RunError: a valid run could not be carried out (exit status 1).
#pragma once

#include <stdexcept>
#include <string>

namespace drumseg {

class InputError : public std::runtime_error {
 public:
  InputError(const std::string& source, const std::string& key, const std::string& problem)
      : std::runtime_error(compose(source, key, problem)),
        source_(source),
        key_(key),
        problem_(problem) {}
  const std::string& source() const { return source_; }
  const std::string& key() const { return key_; }
  const std::string& problem() const { return problem_; }

 private:
  static std::string compose(const std::string& source, const std::string& key,
                             const std::string& problem) {
    // The problem text usually starts with "key = value"; name the key only
    // where it does not.
    std::string m = source.empty() ? std::string() : source + ": ";
    if (!key.empty() && problem.rfind(key, 0) != 0) m += key + ": ";
    return m + problem;
  }
  std::string source_, key_, problem_;
};

class RunError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace drumseg
