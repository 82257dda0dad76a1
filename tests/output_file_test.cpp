// SPDX-License-Identifier: MIT
// drv::OutputFile (drivers/output_file.*): a file appears whole or not at all. A failed write (a full disk,
// simulated with RLIMIT_FSIZE in a child) keeps the old file and leaves no temporary; a symbolic link,
// directory or device at the target is refused and left as it was.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "drivers/candump_log.hpp"
#include "drivers/output_file.hpp"
#include "support/temp_dir.hpp"

namespace drv = gripforce::drv;
namespace fs = std::filesystem;
using gripforce::test::TempDir;

namespace {

std::string readAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void writeFile(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

std::size_t entries(const std::string& dir) {
  return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator{}));
}

/// Runs `body` in a child whose files may not grow beyond limit_bytes (a full disk), with SIGXFSZ ignored so
/// that write(2) fails with EFBIG. Returns the child's exit code (body's result: 0 ok, 1 failed).
int withFileSizeLimit(rlim_t limit_bytes, bool (*body)(const std::string&), const std::string& path) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::signal(SIGXFSZ, SIG_IGN);
    const rlimit lim{limit_bytes, limit_bytes};
    if (::setrlimit(RLIMIT_FSIZE, &lim) != 0) ::_exit(3);
    ::_exit(body(path) ? 0 : 1);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// 1 MiB through OutputFile, then commit.
bool writeOneMebibyte(const std::string& path) {
  drv::OutputFile out;
  if (!out.open(path)) return false;
  const std::string line(1023, 'x');
  for (int i = 0; i < 1024; ++i) {
    if (!out.write(line) || !out.write("\n")) return false;
  }
  return out.commit();
}

}  // namespace

TEST(OutputFile, commitReplacesARegularFileWithTheWholeNewContent) {
  TempDir dir;
  const std::string path = dir.file("out.txt");
  writeFile(path, "old content that is longer than the new one\n");
  drv::OutputFile out;
  ASSERT_TRUE(out.open(path)) << out.error();
  EXPECT_EQ(readAll(path), "old content that is longer than the new one\n");  // untouched until commit
  ASSERT_TRUE(out.write("new "));
  ASSERT_TRUE(out.print("%d %s\n", 42, std::string(2000, 'y').c_str()));  // longer than print's line buffer
  ASSERT_TRUE(out.commit()) << out.error();
  EXPECT_EQ(readAll(path), "new 42 " + std::string(2000, 'y') + "\n");
  EXPECT_EQ(entries(dir.path()), 1u);  // no temporary left
  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  const mode_t umask = ::umask(0);
  ::umask(umask);
  EXPECT_EQ(st.st_mode & 0777, drv::OutputFile::kDefaultMode & ~umask);
}

TEST(OutputFile, failedWriteKeepsTheOldFileAndLeavesNoTemporary) {
  TempDir dir;
  const std::string path = dir.file("out.txt");
  writeFile(path, "the old file\n");
  EXPECT_EQ(withFileSizeLimit(64 * 1024, writeOneMebibyte, path), 1);
  EXPECT_EQ(readAll(path), "the old file\n");
  EXPECT_EQ(entries(dir.path()), 1u);
  // Without the limit the same writer succeeds: the test above failed for the limit, nothing else.
  EXPECT_EQ(withFileSizeLimit(RLIM_INFINITY, writeOneMebibyte, path), 0);
  EXPECT_EQ(fs::file_size(path), 1024u * 1024u);
  EXPECT_EQ(entries(dir.path()), 1u);
}

TEST(OutputFile, failureWithoutAnOldFileLeavesNothing) {
  TempDir dir;
  EXPECT_EQ(withFileSizeLimit(4096, writeOneMebibyte, dir.file("new.txt")), 1);
  EXPECT_EQ(entries(dir.path()), 0u);
}

TEST(OutputFile, symbolicLinkAtTheTargetIsRefusedAndNeitherItNorItsTargetChange) {
  TempDir dir;
  const std::string victim = dir.file("victim.txt");
  writeFile(victim, "precious\n");
  const std::string link = dir.file("link.txt");
  fs::create_symlink(victim, link);
  drv::OutputFile out;
  EXPECT_FALSE(out.open(link));
  EXPECT_NE(out.error().find("link.txt: is a symbolic link"), std::string::npos) << out.error();
  // A link planted between open() and commit() is refused too.
  const std::string later = dir.file("later.txt");
  ASSERT_TRUE(out.open(later)) << out.error();
  ASSERT_TRUE(out.write("new\n"));
  fs::create_symlink(victim, later);
  EXPECT_FALSE(out.commit());
  EXPECT_NE(out.error().find("symbolic link"), std::string::npos) << out.error();
  EXPECT_TRUE(fs::is_symlink(link));
  EXPECT_TRUE(fs::is_symlink(later));
  EXPECT_EQ(readAll(victim), "precious\n");
  EXPECT_EQ(entries(dir.path()), 3u);  // victim and the two links: no temporary
}

TEST(OutputFile, directoryDeviceAndFifoAtTheTargetAreRefused) {
  TempDir dir;
  drv::OutputFile out;
  fs::create_directory(dir.file("sub"));
  EXPECT_FALSE(out.open(dir.file("sub")));
  EXPECT_NE(out.error().find("is a directory"), std::string::npos) << out.error();
  EXPECT_FALSE(out.open("/dev/full"));
  EXPECT_NE(out.error().find("/dev/full: is not a regular file"), std::string::npos) << out.error();
  ASSERT_EQ(::mkfifo(dir.file("fifo").c_str(), 0600), 0);
  EXPECT_FALSE(out.open(dir.file("fifo")));
  EXPECT_NE(out.error().find("not a regular file"), std::string::npos) << out.error();
  EXPECT_FALSE(out.open(dir.file("missing/out.txt")));
  EXPECT_NE(out.error().find("cannot create a temporary file"), std::string::npos) << out.error();
  EXPECT_EQ(entries(dir.path()), 2u);
}

TEST(OutputFile, abandonedOrDestroyedBeforeCommitLeavesTheTargetAsItWas) {
  TempDir dir;
  const std::string path = dir.file("out.txt");
  writeFile(path, "old\n");
  {
    drv::OutputFile out;
    ASSERT_TRUE(out.open(path));
    ASSERT_TRUE(out.write("half"));
    ASSERT_TRUE(out.sync());
  }
  drv::OutputFile out;
  ASSERT_TRUE(out.open(path));
  ASSERT_TRUE(out.write("half"));
  out.abandon();
  EXPECT_FALSE(out.commit());
  EXPECT_EQ(readAll(path), "old\n");
  EXPECT_EQ(entries(dir.path()), 1u);
}

TEST(OutputFile, callerFailureIsKeptAndCommitRefusesTheFile) {
  TempDir dir;
  const std::string path = dir.file("out.log");
  drv::OutputFile out;
  ASSERT_TRUE(out.open(path));
  drv::CanFrame frame;
  frame.time_us = 1'000'000;
  EXPECT_TRUE(drv::writeCandumpLine(out, frame, "vcan0"));
  EXPECT_FALSE(drv::writeCandumpLine(out, frame, "has space"));
  EXPECT_NE(out.error().find("out.log: cannot format a frame (interface name 'has space'"), std::string::npos)
      << out.error();
  EXPECT_FALSE(out.write("more"));
  EXPECT_FALSE(out.commit());
  EXPECT_FALSE(fs::exists(path));
  EXPECT_EQ(entries(dir.path()), 0u);
}
