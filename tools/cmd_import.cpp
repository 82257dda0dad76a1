// SPDX-License-Identifier: MIT
// `gripforce import mrdlab`: real da Vinci tool recordings to candump logs (docs/import.md).
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "drivers/output_file.hpp"
#include "tools/cli.hpp"
#include "tools/import/mrdlab.hpp"

extern char** environ;

namespace gripforce::cli {

namespace {

namespace fs = std::filesystem;

struct ImportCliOptions {
  std::string input;
  std::string output;
  std::string torque = "current";
  std::string jaw = "auto";
  double lever_arm_m = 0.010;
  double torque_constant_nm_per_a = mrdlab::ImportOptions{}.torque_constant_nm_per_a;
  double command_current_a = mrdlab::ImportOptions{}.command_current_a;
  std::string interface_name = "vcan0";
  double start_time_s = 1.7e9;
  bool strict = false;
};

/// A temporary directory removed with everything in it when this goes out of scope.
class TempDir {
 public:
  TempDir() {
    const char* base = std::getenv("TMPDIR");
    std::string pattern =
        std::string(base != nullptr && *base != '\0' ? base : "/tmp") + "/gripforce-import.XXXXXX";
    if (::mkdtemp(pattern.data()) == nullptr) {
      throw std::runtime_error(
          fmt::format("{}: cannot create a temporary directory: {}", pattern, std::strerror(errno)));
    }
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  std::string path_;
};

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// tar -xJf archive -C dir, without a shell.
void extractArchive(const std::string& archive, const std::string& dir) {
  std::vector<std::string> args = {"tar", "-xJf", archive, "-C", dir};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int rc = ::posix_spawnp(&pid, "tar", nullptr, nullptr, argv.data(), environ);
  if (rc != 0) throw std::runtime_error(fmt::format("{}: cannot run tar: {}", archive, std::strerror(rc)));
  int status = 0;
  if (::waitpid(pid, &status, 0) < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    throw std::runtime_error(fmt::format("{}: tar -xJf failed (not an .tar.xz archive?)", archive));
  }
}

/// The jaw a folder's runs are imported as: --jaw left/right, or with auto what the folder's (or archive's)
/// `name` says (mrdlab::jawFromName); `shown` names it in the error.
mrdlab::Jaw resolveJaw(const std::string& choice, const std::string& name, const std::string& shown) {
  if (choice == "left") return mrdlab::Jaw::kLeft;
  if (choice == "right") return mrdlab::Jaw::kRight;
  if (const std::optional<mrdlab::Jaw> jaw = mrdlab::jawFromName(name)) return *jaw;
  throw std::runtime_error(fmt::format(
      "{}: --jaw auto: the name '{}' does not say which jaw was recorded (one part 'L' or 'left', or 'R' or "
      "'right', as in Tool_4_Maryland_L_2); give --jaw left or --jaw right",
      shown, name));
}

/// The name --jaw auto reads for a folder: its own, without a trailing '/' (`.` and `..` resolved).
std::string folderName(const std::string& folder) {
  fs::path p = fs::absolute(fs::path(folder)).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return p.filename().string();
}

void convertOne(const std::string& run_path, const std::string& display_name, const std::string& log_path,
                const mrdlab::ImportOptions& options) {
  const mrdlab::Run run = mrdlab::readRun(run_path, display_name);  // a bad run touches no output
  if (const std::optional<mrdlab::Jaw> said = mrdlab::jawFromHeader(run.header);
      said && *said != options.jaw) {
    std::fprintf(
        stderr,
        "gripforce import mrdlab: warning: %s: its header says 'Used %s spindle' but it is imported as "
        "the %s jaw (--jaw or the folder name); the header is hand-edited upstream, check which is "
        "right\n",
        run.path.c_str(), mrdlab::jawName(*said), mrdlab::jawName(options.jaw));
  }
  // writeRunLog replaces the log and its CSV together or leaves the old ones untouched.
  const mrdlab::ImportStats stats = mrdlab::writeRunLog(run, options, log_path);
  std::printf("%s -> %s: %s jaw%s, %llu cycles, %llu frames%s\n", run.path.c_str(), log_path.c_str(),
              mrdlab::jawName(options.jaw), options.jaw == mrdlab::Jaw::kRight ? " (mirrored)" : "",
              static_cast<unsigned long long>(stats.cycles), static_cast<unsigned long long>(stats.frames),
              stats.gaps > 0 ? fmt::format(", {} time gaps kept as sequence gaps", stats.gaps).c_str() : "");
  if (stats.out_of_range > 0) {
    std::fprintf(
        stderr,
        "gripforce import mrdlab: warning: %s:%zu: %llu cycles left out of the log (a value beyond its "
        "protocol field, e.g. torque beyond +-0.32767 N*m); --strict makes this an error\n",
        run.path.c_str(), stats.first_out_of_range_line, static_cast<unsigned long long>(stats.out_of_range));
  }
}

/// Refuses a symbolic link, device, FIFO or socket anywhere under root: an archive or folder is data, and a
/// link inside it would make the import read (and print lines of) a file outside it. Nothing is followed.
void refuseNonRegularEntries(const std::string& root, const std::string& shown_root) {
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(root, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    const fs::file_status st = it->symlink_status(ec);
    if (ec) break;
    if (fs::is_regular_file(st) || fs::is_directory(st)) continue;
    const std::string shown = shown_root + it->path().lexically_relative(root).string();
    throw std::runtime_error(fmt::format("{}: is {}; import reads regular files only and follows no links",
                                         shown,
                                         fs::is_symlink(st) ? "a symbolic link" : "not a regular file"));
  }
  if (ec) throw std::runtime_error(fmt::format("{}: {}", shown_root, ec.message()));
}

/// Every folder under root (root included) that holds runs, in name order.
std::vector<std::string> foldersWithRuns(const std::string& root) {
  std::vector<std::string> folders;
  if (!mrdlab::listRuns(root).empty()) folders.push_back(root);
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (entry.is_directory() && !mrdlab::listRuns(entry.path().string()).empty()) {
      folders.push_back(entry.path().string());
    }
  }
  std::sort(folders.begin(), folders.end());
  return folders;
}

struct PlannedRun {
  std::string run;    ///< the run file on disk
  std::string shown;  ///< its name in messages
  std::string log;    ///< the log it becomes
  mrdlab::Jaw jaw;    ///< the jaw it is imported as
};

/// `root` is where the folders are on disk; messages name runs as `shown_root` + the path below root, and
/// `root_name` is the name --jaw auto reads for runs directly in root (the archive's name for an archive).
/// Every output name and jaw is planned before anything is written: two runs that would write the same log
/// (`01.TXT` and `01.txt`, or two folders of one name; compared ignoring case, as some file systems do) are
/// refused, naming both.
void convertFolders(const std::vector<std::string>& folders, const std::string& out_dir,
                    const mrdlab::ImportOptions& options, const std::string& jaw_choice,
                    const std::string& input, const std::string& root, const std::string& shown_root,
                    const std::string& root_name) {
  if (folders.empty()) throw std::runtime_error(fmt::format("{}: no run files (digits.TXT) found", input));
  std::vector<PlannedRun> plan;
  std::map<std::string, std::size_t> by_log;  // lower-case log name -> index in plan
  for (const std::string& folder : folders) {
    const std::string prefix = folders.size() > 1 ? fs::path(folder).filename().string() + "_" : "";
    const bool is_root = fs::path(folder) == fs::path(root);
    const std::string shown_folder =
        is_root ? input : shown_root + fs::path(folder).lexically_relative(root).string();
    const mrdlab::Jaw jaw =
        resolveJaw(jaw_choice, is_root ? root_name : fs::path(folder).filename().string(), shown_folder);
    for (const std::string& run : mrdlab::listRuns(folder)) {
      PlannedRun p{run, shown_root + fs::path(run).lexically_relative(root).string(),
                   (fs::path(out_dir) / (prefix + fs::path(run).stem().string() + ".log")).string(), jaw};
      std::string key = fs::path(p.log).filename().string();
      std::transform(key.begin(), key.end(), key.begin(), [](unsigned char c) { return std::tolower(c); });
      const auto [it, fresh] = by_log.emplace(key, plan.size());
      if (!fresh) {
        throw std::runtime_error(fmt::format("{} and {} would both be written to {}; rename one of them",
                                             plan[it->second].shown, p.shown, p.log));
      }
      plan.push_back(std::move(p));
    }
  }
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir)) {
    throw std::runtime_error(
        fmt::format("{}: cannot create the output directory: {}", out_dir, ec.message()));
  }
  for (const PlannedRun& p : plan) {
    mrdlab::ImportOptions run_options = options;
    run_options.jaw = p.jaw;
    convertOne(p.run, p.shown, p.log, run_options);
  }
}

void runImport(const ImportCliOptions& o) {
  mrdlab::ImportOptions options;
  options.torque = o.torque == "command"  ? mrdlab::TorqueSurrogate::kCommand
                   : o.torque == "sensor" ? mrdlab::TorqueSurrogate::kSensor
                                          : mrdlab::TorqueSurrogate::kCurrent;
  options.lever_arm_m = o.lever_arm_m;
  options.torque_constant_nm_per_a = o.torque_constant_nm_per_a;
  options.command_current_a = o.command_current_a;
  options.interface_name = o.interface_name;
  options.start_time_us = std::llround(o.start_time_s * 1e6);
  options.strict_range = o.strict;
  try {
    if (drv::isStdoutPath(o.output))  // writeRunLog says the same; a folder import would make a folder "-"
      throw std::runtime_error(
          "-o -: an imported run is a log and its truth CSV beside it; give a file name");
    if (endsWith(o.input, ".tar.xz") || endsWith(o.input, ".txz")) {
      if (!fs::is_regular_file(o.input))
        throw std::runtime_error(fmt::format("{}: no such archive", o.input));
      const TempDir tmp;
      extractArchive(o.input, tmp.path());
      refuseNonRegularEntries(tmp.path(), o.input + ":");
      std::string archive_name = fs::path(o.input).filename().string();
      archive_name.resize(archive_name.size() - (endsWith(archive_name, ".txz") ? 4 : 7));
      convertFolders(foldersWithRuns(tmp.path()), o.output, options, o.jaw, o.input, tmp.path(),
                     o.input + ":", archive_name);
    } else if (fs::is_directory(o.input)) {
      refuseNonRegularEntries(o.input, (fs::path(o.input) / "").string());
      convertFolders(foldersWithRuns(o.input), o.output, options, o.jaw, o.input, o.input,
                     (fs::path(o.input) / "").string(), folderName(o.input));
    } else {
      if (const std::string problem = drv::outputProblem(o.output, {o.input}); !problem.empty())
        throw std::runtime_error(problem);
      options.jaw = resolveJaw(o.jaw, folderName(fs::absolute(fs::path(o.input)).parent_path().string()),
                               o.input + " (its folder)");
      convertOne(o.input, o.input, o.output, options);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gripforce import mrdlab: %s\n", e.what());
    throw CLI::RuntimeError(kExitBadInput);
  }
}

}  // namespace

void addImportCommand(CLI::App& app) {
  auto* import =
      app.add_subcommand("import", "Convert real recordings to candump logs in the default protocol");
  import->require_subcommand(1);
  auto opts = std::make_shared<ImportCliOptions>();
  auto* cmd =
      import->add_subcommand("mrdlab",
                             "MRDLab mis-tool-characterization runs (da Vinci tool bench, 1 kHz): the drive "
                             "spindle becomes the recorded jaw's motor (2 left, 3 right), "
                             "the jaw torque sensor that jaw's force of frame 0x300 (docs/import.md)");
  cmd->add_option(
         "input", opts->input,
         "A run file (XY.TXT), a folder of runs, or a .tar.xz archive of folders (extracted to a temporary "
         "directory; a symbolic link or other non-regular file inside is refused)")
      ->required();
  cmd->add_option(
         "-o,--output", opts->output,
         "Output candump log for a run file; output directory (one LOG per run) for a folder or archive")
      ->required();
  cmd->add_option(
         "--torque", opts->torque,
         "Motor torque surrogate: current (measured current x torque constant), command (drive command x "
         "command current x torque constant) or sensor (drive spindle torque sensor)")
      ->check(CLI::IsMember({"current", "command", "sensor"}))
      ->capture_default_str();
  cmd->add_option(
         "--jaw", opts->jaw,
         "The tool jaw the run recorded: left, right (mirrored into the left jaw's signs and written "
         "on the right jaw's frames), or auto: what the folder or archive name says (an 'L'/'left' or "
         "'R'/'right' part, as in Tool_4_Maryland_L_2); an error if it says neither or both")
      ->check(CLI::IsMember({"left", "right", "auto"}))
      ->capture_default_str();
  cmd->add_option("--lever-arm-m", opts->lever_arm_m,
                  "Nominal contact lever arm: force = jaw torque / lever [m]")
      ->check(CLI::Range(1e-4, 0.1))
      ->capture_default_str();
  cmd->add_option("--torque-constant-nm-per-a", opts->torque_constant_nm_per_a,
                  "Spindle torque per drive motor ampere [N*m/A]")
      ->check(CLI::Range(1e-3, 100.0))
      ->capture_default_str();
  cmd->add_option("--command-current-a", opts->command_current_a,
                  "Drive motor current per unit of drive command [A] (negative: the bench's command sign)")
      ->check(CLI::Range(-100.0, 100.0))
      ->capture_default_str();
  cmd->add_option("--interface", opts->interface_name, "Interface name written on every log line")
      ->check([](const std::string& s) -> std::string {
        if (s.empty() || s.size() > 15) return "interface name must be 1..15 characters";
        if (s.find_first_of(" \t()#") != std::string::npos)
          return "interface name must not contain spaces, (, ) or #";
        return {};
      })
      ->capture_default_str();
  cmd->add_option("--start-time-s", opts->start_time_s,
                  "Log time of the run's t = 0 [s since the Unix epoch]")
      ->check(CLI::Range(0.0, 9.2e9))
      ->capture_default_str();
  cmd->add_flag(
      "--strict", opts->strict,
      "Fail on a value beyond its protocol field (default: leave that cycle out of the log and warn)");
  cmd->callback([opts] { runImport(*opts); });
}

}  // namespace gripforce::cli
