// SPDX-License-Identifier: MIT
#include "drivers/output_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <vector>

namespace gripforce::drv {
namespace {

/// Attempts at a fresh temporary name before giving up (each collision is a 1 in 2^48 event unless
/// someone plants names).
constexpr int kTempNameAttempts = 100;

std::string errnoText() { return std::strerror(errno); }

std::string directoryOf(const std::string& path) {
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return dir.empty() ? "." : dir;
}

}  // namespace

bool isStdoutPath(const std::string& path) { return path == OutputFile::kStdoutPath; }

std::string outputTargetProblem(const std::string& path) {
  if (isStdoutPath(path)) return "";
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) return errno == ENOENT ? "" : errnoText();
  if (S_ISREG(st.st_mode)) return "";
  if (S_ISLNK(st.st_mode)) return "is a symbolic link; refusing to write through or replace it";
  if (S_ISDIR(st.st_mode)) return "is a directory";
  return "is not a regular file (a device, FIFO or socket); refusing to replace it";
}

std::string outputProblem(const std::string& output, const std::vector<std::string>& inputs) {
  if (const std::string problem = outputTargetProblem(output); !problem.empty())
    return output + ": " + problem;
  struct stat out {};
  const bool exists =
      isStdoutPath(output) ? ::fstat(STDOUT_FILENO, &out) == 0 : ::stat(output.c_str(), &out) == 0;
  if (!exists) return "";  // a new file is no input
  for (const std::string& input : inputs) {
    struct stat in {};
    if (input.empty() || isStdoutPath(input) || ::stat(input.c_str(), &in) != 0) continue;
    if (in.st_dev == out.st_dev && in.st_ino == out.st_ino) {
      const std::string shown = isStdoutPath(output) ? "standard output" : output;
      return shown + ": is also the input " + input +
             "; refusing to overwrite an input (write to another file)";
    }
  }
  return "";
}

OutputFile::~OutputFile() { abandon(); }

bool OutputFile::fail(const std::string& what) {
  if (!failed_)
    error_ = (to_stdout_ ? std::string("standard output") : path_) + ": " +
             what;  // the first failure is the cause
  failed_ = true;
  return false;
}

bool OutputFile::open(const std::string& path, mode_t mode) {
  abandon();
  path_ = path;
  error_.clear();
  failed_ = false;
  used_ = 0;
  to_stdout_ = false;
  if (isStdoutPath(path)) {
    std::fflush(stdout);  // anything printed through stdio goes first
    to_stdout_ = true;
    fd_ = STDOUT_FILENO;
    if (!buffer_) buffer_ = std::make_unique<char[]>(kBufferBytes);
    return true;
  }
  const std::string name = std::filesystem::path(path).filename().string();
  if (name.empty() || name == "." || name == "..") return fail("not a file name");
  if (const std::string problem = outputTargetProblem(path); !problem.empty()) return fail(problem);
  const std::string dir = directoryOf(path);
  std::random_device random;
  for (int attempt = 0; attempt < kTempNameAttempts; ++attempt) {
    char suffix[16];
    std::snprintf(suffix, sizeof suffix, "%04x%04x%04x", random() & 0xFFFF, random() & 0xFFFF,
                  random() & 0xFFFF);
    const std::string temp = dir + "/." + name + ".tmp-" + suffix;
    fd_ = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, mode);
    if (fd_ >= 0) {
      temp_path_ = temp;
      break;
    }
    if (errno != EEXIST) return fail("cannot create a temporary file in " + dir + ": " + errnoText());
  }
  if (fd_ < 0) return fail("cannot find a free temporary name in " + dir);
  if (!buffer_) buffer_ = std::make_unique<char[]>(kBufferBytes);
  return true;
}

int writeAll(int fd, const char* data, std::size_t size) {
  for (std::size_t done = 0; done < size;) {
    const ssize_t n = ::write(fd, data + done, size - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    done += static_cast<std::size_t>(n);
  }
  return 0;
}

bool OutputFile::flushBuffer() {
  const int err = writeAll(fd_, buffer_.get(), used_);
  used_ = 0;
  if (err != 0) return fail(std::string("write failed: ") + std::strerror(err));
  return true;
}

bool OutputFile::write(std::string_view bytes) {
  if (failed_) return false;
  if (fd_ < 0) return fail("write after sync or without open");
  while (!bytes.empty()) {
    if (used_ == kBufferBytes && !flushBuffer()) return false;
    const std::size_t n = std::min(bytes.size(), kBufferBytes - used_);
    std::memcpy(buffer_.get() + used_, bytes.data(), n);
    used_ += n;
    bytes.remove_prefix(n);
  }
  return true;
}

bool OutputFile::print(const char* format, ...) {
  char line[512];
  va_list args;
  va_start(args, format);
  const int n = std::vsnprintf(line, sizeof line, format, args);
  va_end(args);
  if (n < 0) return fail("cannot format a line");
  if (static_cast<std::size_t>(n) < sizeof line)
    return write(std::string_view(line, static_cast<std::size_t>(n)));
  std::vector<char> big(static_cast<std::size_t>(n) + 1);
  va_start(args, format);
  std::vsnprintf(big.data(), big.size(), format, args);
  va_end(args);
  return write(std::string_view(big.data(), static_cast<std::size_t>(n)));
}

bool OutputFile::sync() {
  if (failed_) return false;
  if (!isOpen()) return fail("sync without open");
  if (fd_ < 0) return true;  // synced already
  if (to_stdout_) {          // a pipe or terminal cannot be fsynced, and standard output is not ours to close
    const bool flushed = flushBuffer();
    fd_ = -1;
    return flushed;
  }
  bool ok = flushBuffer();
  if (ok && ::fsync(fd_) != 0) ok = fail("fsync failed: " + errnoText());
  if (::close(fd_) != 0 && ok) ok = fail("close failed: " + errnoText());
  fd_ = -1;
  return ok;
}

bool OutputFile::commit() {
  if (!sync()) {
    abandon();
    return false;
  }
  if (to_stdout_) {
    to_stdout_ = false;
    return true;
  }
  // Checked again: the target may have changed since open(). rename() never follows a link at the target,
  // but it would replace the link itself, or a device node.
  if (const std::string problem = outputTargetProblem(path_); !problem.empty()) {
    fail(problem);
    abandon();
    return false;
  }
  if (::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    fail("cannot rename " + temp_path_ + " over it: " + errnoText());
    abandon();
    return false;
  }
  temp_path_.clear();
  // The rename is durable only once the directory is synced.
  const std::string dir = directoryOf(path_);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) return fail("written, but cannot open " + dir + " to sync it: " + errnoText());
  const bool synced = ::fsync(dfd) == 0;
  const std::string why = synced ? "" : errnoText();
  ::close(dfd);
  if (!synced) return fail("written, but fsync of " + dir + " failed: " + why);
  return true;
}

void OutputFile::abandon() {
  if (to_stdout_) {  // what reached standard output stays there; the rest is dropped
    fd_ = -1;
    to_stdout_ = false;
    used_ = 0;
    return;
  }
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  if (!temp_path_.empty()) ::unlink(temp_path_.c_str());
  temp_path_.clear();
  used_ = 0;
}

}  // namespace gripforce::drv
