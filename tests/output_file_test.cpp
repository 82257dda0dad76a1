// SPDX-License-Identifier: MIT
// drv::OutputFile (drivers/output_file.*): a file appears whole or not at all. A failed write (a full disk,
// simulated with RLIMIT_FSIZE in a child) keeps the old file and leaves no temporary; a symbolic link,
// directory or device at the target is refused and left as it was. "-" is standard output; outputProblem
// refuses an output that is one of the inputs under any name (st_dev/st_ino).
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

TEST(OutputFile, dashIsStandardOutputAndNoFileNamedDashAppears) {
  TempDir dir;
  const std::string capture = dir.file("stdout");
  // Standard output redirected to a file, as a shell would (in a child: the test runner's own stays as it
  // was).
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (::chdir(dir.path().c_str()) != 0) ::_exit(3);
    std::FILE* f = std::freopen(capture.c_str(), "w", stdout);
    if (f == nullptr) ::_exit(3);
    std::printf("before ");  // stdio's buffer goes first
    drv::OutputFile out;
    const bool ok =
        out.open("-") && out.toStdout() && out.write("data 1\n") && out.print("data %d\n", 2) && out.commit();
    ::_exit(ok ? 0 : 1);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_EQ(readAll(capture), "before data 1\ndata 2\n");
  EXPECT_FALSE(fs::exists(dir.file("-")));
  EXPECT_EQ(entries(dir.path()), 1u) << "no temporary, no file named '-'";
}

TEST(OutputFile, writeErrorOnStandardOutputNamesIt) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (std::freopen("/dev/full", "w", stdout) == nullptr) ::_exit(3);
    drv::OutputFile out;
    const bool ok = out.open("-") && out.write("x") && out.commit();
    ::_exit(!ok && out.error().rfind("standard output: write failed", 0) == 0 ? 0 : 1);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "commit on /dev/full must fail with 'standard output: write failed'";
}

TEST(OutputProblem, anInputUnderAnyNameIsRefused) {
  TempDir dir;
  const std::string in = dir.file("in.log");
  writeFile(in, "data");
  ASSERT_EQ(::link(in.c_str(), dir.file("hard.log").c_str()), 0);
  fs::create_directory(dir.file("sub"));
  const std::string other_name = dir.file("sub") + "/../in.log";
  for (const std::string& out : {in, dir.file("hard.log"), other_name}) {
    const std::string problem = drv::outputProblem(out, {"", dir.file("unrelated.log"), in});
    EXPECT_NE(problem.find(out + ": is also the input " + in), std::string::npos) << out << ": " << problem;
  }
  EXPECT_EQ(drv::outputProblem(dir.file("new.log"), {in}), "") << "a file that does not exist yet";
  writeFile(dir.file("other.log"), "x");
  EXPECT_EQ(drv::outputProblem(dir.file("other.log"), {in}), "") << "another existing file";
  ASSERT_EQ(::symlink(in.c_str(), dir.file("link.log").c_str()), 0);
  EXPECT_NE(drv::outputProblem(dir.file("link.log"), {in}).find("is a symbolic link"), std::string::npos);
  EXPECT_EQ(readAll(in), "data");
}

TEST(OutputProblem, standardOutputThatIsAnInputIsRefused) {
  TempDir dir;
  const std::string in = dir.file("in.log");
  writeFile(in, "data");
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (std::freopen(in.c_str(), "a", stdout) == nullptr) ::_exit(3);  // `cmd in.log -o - >> in.log`
    const std::string problem = drv::outputProblem("-", {in});
    ::_exit(problem.find("standard output: is also the input") != std::string::npos ? 0 : 1);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_EQ(drv::outputProblem("-", {in}), "") << "the test runner's stdout is no input";
}
