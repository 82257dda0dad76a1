// SPDX-License-Identifier: MIT
#pragma once
// An output file that appears whole or not at all (docs/security.md, "Output files"): written to a unique
// temporary beside the target, synced, then renamed over it. On any failure the temporary is removed and
// the old target is left as it was; a symbolic link, directory, device, FIFO or socket at the target path
// is refused, never written through or replaced. For every file the offline tools write (not for the RT
// thread: it allocates and blocks).
// The path "-" (kStdoutPath) is standard output: bytes go there as they are written (in kBufferBytes
// blocks), commit() flushes them, and nothing can be taken back: a failure after the first block leaves
// what was written. A command that writes data to standard output prints its messages to standard error.
#include <sys/types.h>

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace gripforce::drv {

class OutputFile {
 public:
  static constexpr std::size_t kBufferBytes = std::size_t{64} * 1024;  ///< writes are gathered up to this
  static constexpr mode_t kDefaultMode = 0644;  ///< permissions of a new file (before the umask)

  static constexpr const char* kStdoutPath = "-";  ///< the path that means standard output

  OutputFile() = default;
  ~OutputFile();  ///< an uncommitted file is abandoned
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;

  /// Checks the target and creates the temporary (O_CREAT|O_EXCL|O_NOFOLLOW|O_CLOEXEC, `mode`). On failure
  /// returns false and error() says "path: reason".
  [[nodiscard]] bool open(const std::string& path, mode_t mode = kDefaultMode);
  /// Appends bytes. False once any write failed (the error is kept; later calls fail too).
  [[nodiscard]] bool write(std::string_view bytes);
  /// Appends printf-formatted text (a line may be of any length).
  [[nodiscard]] bool print(const char* format, ...) __attribute__((format(printf, 2, 3)));
  /// Flushes, fsyncs and closes the temporary: the step that fails on a full disk. Call it for every file
  /// of a set before committing any, so that a set (a log and its CSV) is replaced together or not at all.
  [[nodiscard]] bool sync();
  /// sync() if not done, then renames the temporary over the target (re-checked: absent or a regular file)
  /// and fsyncs the directory. False with error() on failure; the target is then untouched.
  [[nodiscard]] bool commit();
  /// Removes the temporary; the target is untouched. Safe to call at any time and twice.
  void abandon();

  /// Marks the file failed for a caller's reason (error() becomes "path: what" unless it failed before), so
  /// that commit() refuses it. Returns false.
  bool fail(const std::string& what);

  [[nodiscard]] bool isOpen() const { return !temp_path_.empty() || to_stdout_; }
  [[nodiscard]] bool toStdout() const { return to_stdout_; }
  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] const std::string& error() const { return error_; }

 private:
  bool flushBuffer();

  std::string path_;       ///< the target
  std::string temp_path_;  ///< the temporary while open, else empty
  int fd_ = -1;            ///< the temporary, until sync()
  std::unique_ptr<char[]> buffer_;
  std::size_t used_ = 0;  ///< bytes of buffer_ not yet written [B]
  bool failed_ = false;
  bool to_stdout_ = false;  ///< opened as kStdoutPath: fd_ is standard output, no temporary
  std::string error_;
};

/// Writes all `size` bytes to `fd`, retrying short writes and EINTR. Returns 0, or the errno that stopped it.
[[nodiscard]] int writeAll(int fd, const char* data, std::size_t size);

/// True for the path that means standard output ("-").
[[nodiscard]] bool isStdoutPath(const std::string& path);

/// Why `path` may not be replaced by an output file (a symbolic link, a directory, not a regular file), or ""
/// if it is absent, a regular file or "-" (standard output).
[[nodiscard]] std::string outputTargetProblem(const std::string& path);

/// The check every command with inputs and an output makes before it reads or writes anything:
/// outputTargetProblem(output), then whether the output is one of the inputs (the same file by st_dev and
/// st_ino, so a second name, a hard link or a symbolic link to an input counts; for "-", whatever standard
/// output is). Returns "output: reason" ("x.log: is also the input x.log; ...") or "" if it may be written.
[[nodiscard]] std::string outputProblem(const std::string& output, const std::vector<std::string>& inputs);

}  // namespace gripforce::drv
