// SPDX-License-Identifier: MIT
#pragma once
// An output file that appears whole or not at all (docs/security.md, "Output files"): written to a unique
// temporary beside the target, synced, then renamed over it. On any failure the temporary is removed and
// the old target is left as it was; a symbolic link, directory, device, FIFO or socket at the target path
// is refused, never written through or replaced. For every file the offline tools write (not for the RT
// thread: it allocates and blocks).
#include <sys/types.h>

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

namespace gripforce::drv {

class OutputFile {
 public:
  static constexpr std::size_t kBufferBytes = std::size_t{64} * 1024;  ///< writes are gathered up to this
  static constexpr mode_t kDefaultMode = 0644;  ///< permissions of a new file (before the umask)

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

  [[nodiscard]] bool isOpen() const { return !temp_path_.empty(); }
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
  std::string error_;
};

/// Writes all `size` bytes to `fd`, retrying short writes and EINTR. Returns 0, or the errno that stopped it.
[[nodiscard]] int writeAll(int fd, const char* data, std::size_t size);

/// Why `path` may not be replaced by an output file (a symbolic link, a directory, not a regular file), or ""
/// if it is absent or a regular file.
[[nodiscard]] std::string outputTargetProblem(const std::string& path);

}  // namespace gripforce::drv
