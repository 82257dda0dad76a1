// SPDX-License-Identifier: MIT
// `gripforce import mrdlab` (tools/import/mrdlab.*, tools/cmd_import.cpp): the column mapping and scales on a
// tiny synthetic run, clear errors for malformed files, and the real archives of ../shared/datasets read in
// place (decompressed to a temporary directory; a visible skip where they are absent).
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include "support/temp_dir.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "drivers/candump_log.hpp"
#include "drivers/protocol.hpp"
#include "tools/import/mrdlab.hpp"

namespace mrdlab = gripforce::cli::mrdlab;
namespace drv = gripforce::drv;
namespace fs = std::filesystem;

namespace {

using gripforce::test::TempDir;

void writeFile(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string errorOf(const std::string& path) {
  try {
    (void)mrdlab::readRun(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

int run(const std::string& command) {
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

const std::string kHeader =
    "%This file containts data collection\n"
    "%torque0AverageTorque=224.67\n"
    "%Back-end Time [ms], Back-end CUI Encoder [counts], ...\n";

const std::string kGripforce = std::string(GRIPFORCE_BINARY_DIR) + "/tools/gripforce";
const std::string kDataset = std::string(GRIPFORCE_SHARED_DIR) + "/datasets/mrdlab-mis-tool";

}  // namespace

TEST(MrdlabImport, tinySyntheticRunMapsColumnsToTheProtocolWithDocumentedScales) {
  TempDir dir;
  // time, spindle enc, spindle torque, current, jaw enc, jaw torque, load cmd, drive cmd, gear enc, target
  writeFile(dir.file("12.TXT"), kHeader +
                                    "0.000,100.00,2000.00,0.100,800.00,-1000.00,0.40,0.05,1259.00,0.00\n"
                                    "0.001,110.00,2100.00,0.120,801.00,-1200.00,0.40,0.06,1258.00,0.00\r\n"
                                    "0.002,-120.00,-2200.00,-0.140,802.00,-1400.00,0.40,-0.07,1253.00,0.00\n"
                                    "\n");
  const mrdlab::Run r = mrdlab::readRun(dir.file("12.TXT"));
  ASSERT_EQ(r.rows.size(), 3u);
  EXPECT_EQ(r.header.size(), 3u);
  EXPECT_EQ(r.line_of_row[2], 6u);

  for (const auto surrogate : {mrdlab::TorqueSurrogate::kCurrent, mrdlab::TorqueSurrogate::kCommand,
                               mrdlab::TorqueSurrogate::kSensor}) {
    mrdlab::ImportOptions o;
    o.torque = surrogate;
    o.lever_arm_m = 0.008;
    o.start_time_us = 5'000'000;
    const std::string log = dir.file("12.log");
    const mrdlab::ImportStats stats = mrdlab::writeRunLog(r, o, log);
    EXPECT_EQ(stats.cycles, 3u);
    EXPECT_EQ(stats.frames, 15u);
    const auto records = drv::readCandumpLog(log);
    ASSERT_EQ(records.size(), 15u);
    const drv::Codec codec;
    for (std::size_t k = 0; k < 3; ++k) {
      const mrdlab::Row& row = r.rows[k];
      for (std::size_t m = 0; m < 4; ++m) {
        const auto& rec = records[5 * k + m];
        EXPECT_EQ(rec.ifaceName(), "vcan0");
        EXPECT_EQ(rec.frame.time_us,
                  5'000'000 + static_cast<std::int64_t>(k) * 1000 + static_cast<std::int64_t>(m) * 125);
        drv::MotorFeedback fb;
        ASSERT_EQ(codec.decodeMotor(rec.frame, fb), drv::DecodeStatus::kOk);
        EXPECT_EQ(fb.sequence, k);
        if (m != 2) {  // drives the bench does not have: zero, not enabled
          EXPECT_EQ(fb.status, 0);
          EXPECT_EQ(fb.position_rad, 0.0);
          EXPECT_EQ(fb.torque_nm, 0.0);
          continue;
        }
        EXPECT_EQ(fb.status, drv::motor_status::kEnabled);
        EXPECT_NEAR(fb.position_rad, row.spindle_counts * 0.00076699, 0.6e-6);
        const double expected = surrogate == mrdlab::TorqueSurrogate::kCurrent ? row.current_a * 0.64
                                : surrogate == mrdlab::TorqueSurrogate::kCommand
                                    ? row.drive_command * -2.05 * 0.64
                                    : row.spindle_torque_counts * 0.000039811;
        EXPECT_NEAR(fb.torque_nm, expected, 0.6e-5) << "cycle " << k;
      }
      drv::SensorForce f;
      ASSERT_EQ(codec.decodeSensor(records[5 * k + 4].frame, f), drv::DecodeStatus::kOk);
      EXPECT_EQ(f.sequence, k);
      // Grip force = −(jaw torque) / lever arm: the resistive load reads positive.
      EXPECT_NEAR(f.force_n[0], -row.jaw_torque_counts * 0.000039811 / 0.008, 0.6e-3);
      EXPECT_EQ(f.force_n[1], 0.0);
    }
    // Truth CSV beside the log: header with units and the jaw angle truth in rad.
    std::ifstream csv(log + ".truth.csv");
    std::string header, first;
    std::getline(csv, header);
    std::getline(csv, first);
    EXPECT_EQ(header.rfind("time_s,seq,q_m_jaw_l_rad,tau_jaw_l_nm,", 0), 0u) << header;
    EXPECT_NE(first.find(",1.25663706"), std::string::npos)
        << "800 counts × 0.09° = 1.25663706 rad: " << first;
    EXPECT_NE(header.find(",force_true_l_n,force_true_r_n,load_command_a"), std::string::npos) << header;
    EXPECT_NE(first.find(",nan,0.4"), std::string::npos)
        << "no right jaw: NaN, never a measured zero: " << first;
  }
}

TEST(MrdlabImport, timeGapsAreKeptAsSequenceGaps) {
  TempDir dir;
  writeFile(dir.file("00.TXT"), kHeader +
                                    "0.254,1,1,0.1,1,1,0.4,0.1,1,0\n"
                                    "0.255,1,1,0.1,1,1,0.4,0.1,1,0\n"
                                    "0.258,1,1,0.1,1,1,0.4,0.1,1,0\n");
  const mrdlab::ImportStats stats =
      mrdlab::writeRunLog(mrdlab::readRun(dir.file("00.TXT")), {}, dir.file("g.log"));
  EXPECT_EQ(stats.gaps, 1u);
  const auto records = drv::readCandumpLog(dir.file("g.log"));
  drv::SensorForce f;
  const drv::Codec codec;
  const std::array<unsigned, 3> expected_seq{254, 255, 2};  // cycle 258 wraps to 2
  for (std::size_t k = 0; k < 3; ++k) {
    ASSERT_EQ(codec.decodeSensor(records[5 * k + 4].frame, f), drv::DecodeStatus::kOk);
    EXPECT_EQ(f.sequence, expected_seq[k]);
  }
  EXPECT_EQ(records[10].frame.time_us, 1'700'000'000'000'000 + 258'000);
}

TEST(MrdlabImport, valueBeyondItsProtocolFieldLeavesTheCycleOutOrFailsWhenStrict) {
  TempDir dir;
  // Row 2: 1.0 A × 0.64 N·m/A = 0.64 N·m, beyond the torque field's ±0.32767 N·m.
  writeFile(dir.file("07.TXT"), kHeader +
                                    "0.000,1,1,0.1,1,1,0.4,0.1,1,0\n"
                                    "0.001,1,1,1.0,1,1,0.4,0.1,1,0\n"
                                    "0.002,1,1,0.1,1,1,0.4,0.1,1,0\n");
  const mrdlab::Run r = mrdlab::readRun(dir.file("07.TXT"));
  const mrdlab::ImportStats stats = mrdlab::writeRunLog(r, {}, dir.file("o.log"));
  EXPECT_EQ(stats.cycles, 2u);
  EXPECT_EQ(stats.out_of_range, 1u);
  EXPECT_EQ(stats.first_out_of_range_line, 5u);
  const auto records = drv::readCandumpLog(dir.file("o.log"));
  ASSERT_EQ(records.size(), 10u) << "the cycle is left out, never clipped";
  drv::MotorFeedback fb;
  ASSERT_EQ(drv::Codec{}.decodeMotor(records[5 + 2].frame, fb), drv::DecodeStatus::kOk);
  EXPECT_EQ(fb.sequence, 2u) << "the consumer sees a sequence gap";
  std::ifstream csv(dir.file("o.log.truth.csv"));
  std::string line;
  std::size_t rows = 0;
  while (std::getline(csv, line)) ++rows;
  EXPECT_EQ(rows, 1u + 2u) << "the truth CSV matches the log";

  mrdlab::ImportOptions strict;
  strict.strict_range = true;
  try {
    (void)mrdlab::writeRunLog(r, strict, dir.file("s.log"));
    FAIL() << "strict mode must reject the run";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("07.TXT:5: a value does not fit its protocol field"),
              std::string::npos)
        << e.what();
  }
}

TEST(MrdlabImport, malformedFilesAreRejectedNamingFileAndLine) {
  TempDir dir;
  const std::string good = "0.000,1,2,3,4,5,6,7,8,9\n";
  struct Case {
    std::string body;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {good + "0.001,1,2,3,4,5,6,7,8\n", ":5: 9 columns, expected 10"},
      {good + "0.001,1,2,3,4,5,6,7,8,9,10\n", ":5: more than 10 columns"},
      {good + "0.001,1,2,abc,4,5,6,7,8,9\n", ":5: column 4: 'abc' is not a finite number"},
      {good + "0.001,1,2,,4,5,6,7,8,9\n", ":5: column 4: '' is not a finite number"},
      {good + "0.001,1,2,nan,4,5,6,7,8,9\n", ":5: column 4"},
      {good + "0.000,1,2,3,4,5,6,7,8,9\n", ":5: time 0 s does not increase"},
      {good + "%late header\n", ":5: header line"},
      {"", ": no data rows"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string path = dir.file("bad" + std::to_string(i) + ".TXT");
    writeFile(path, kHeader + cases[i].body);
    const std::string message = errorOf(path);
    EXPECT_EQ(message.rfind(path, 0), 0u) << message;
    EXPECT_NE(message.find(cases[i].expected), std::string::npos) << message;
  }
  EXPECT_NE(errorOf(dir.file("missing.TXT")).find("missing.TXT: cannot open"), std::string::npos);
}

TEST(MrdlabImport, cliRejectsBadInputWithExitCode2AndLeavesNoPartialLog) {
  TempDir dir;
  writeFile(dir.file("01.TXT"), kHeader + "0.000,1,2,3,4,5,6,7,8,9\n0.001,1,2,3,4,5,6,7\n");
  EXPECT_EQ(run(kGripforce + " import mrdlab --jaw left " + dir.file("01.TXT") + " -o " + dir.file("o.log") +
                " 2>/dev/null"),
            2);
  EXPECT_FALSE(fs::exists(dir.file("o.log")));
  EXPECT_FALSE(fs::exists(dir.file("o.log.truth.csv")));
  EXPECT_NE(run(kGripforce + " import mrdlab --jaw left " + dir.file("01.TXT") +
                " -o x.log --lever-arm-m 0 2>/dev/null"),
            0);
  EXPECT_NE(run(kGripforce + " import mrdlab --jaw left " + dir.file("01.TXT") +
                " -o x.log --torque volts 2>/dev/null"),
            0);
  EXPECT_EQ(run(kGripforce + " import mrdlab --help >/dev/null"), 0);
}

TEST(MrdlabImport, realArchivesReadAndConvertInPlace) {
  const std::vector<std::string> archives = {kDataset + "/Tool_4_Maryland_L_2.tar.xz",
                                             kDataset + "/Tool_4_Maryland_L_4.tar.xz"};
  for (const std::string& archive : archives) {
    if (!fs::exists(archive)) GTEST_SKIP() << "dataset absent: " << archive << " (CI has ../shared/datasets)";
  }
  for (const std::string& archive : archives) {
    TempDir dir;
    ASSERT_EQ(run("tar -xJf '" + archive + "' -C '" + dir.path() + "'"), 0) << archive;
    const std::string folder = (fs::path(dir.path()) / fs::path(archive).stem().stem()).string();
    const std::vector<std::string> runs = mrdlab::listRuns(folder);
    ASSERT_GE(runs.size(), 20u) << folder;
    std::size_t converted = 0;
    for (std::size_t i = 0; i < runs.size(); ++i) {
      const mrdlab::Run r = mrdlab::readRun(runs[i]);
      ASSERT_GE(r.rows.size(), 19'000u) << runs[i];
      // 1 kHz: the median step is 1 ms.
      std::vector<double> dt;
      for (std::size_t k = 1; k < r.rows.size(); ++k) dt.push_back(r.rows[k].time_s - r.rows[k - 1].time_s);
      std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
      EXPECT_NEAR(dt[dt.size() / 2], 1e-3, 1e-6) << runs[i];
      // Every run converts; a cycle beyond a protocol field (a transient of the bench) is rare.
      const std::string log = dir.file("run.log");
      const mrdlab::ImportStats stats = mrdlab::writeRunLog(r, {}, log);
      EXPECT_EQ(stats.cycles + stats.out_of_range, r.rows.size());
      EXPECT_LE(stats.out_of_range, r.rows.size() / 200) << runs[i];
      EXPECT_EQ(stats.gaps, 0u) << runs[i];
      if (i % 5 != 0) continue;  // decode a spread of runs (every torque level of some frequencies)
      const auto records = drv::readCandumpLog(log);
      ASSERT_EQ(records.size(), 5 * stats.cycles);
      const drv::Codec codec;
      double force_sum = 0.0;
      for (std::size_t k = 0; k < stats.cycles; ++k) {
        drv::SensorForce f;
        ASSERT_EQ(codec.decodeSensor(records[5 * k + 4].frame, f), drv::DecodeStatus::kOk);
        force_sum += f.force_n[0];
        ASSERT_LT(std::abs(f.force_n[0]), 30.0);
      }
      // The documented sign: the bench's resistive load is a positive grip force on average.
      EXPECT_GT(force_sum / static_cast<double>(stats.cycles), 0.0) << runs[i];
      ++converted;
    }
    EXPECT_GE(converted, 4u);
  }
}

TEST(MrdlabImport, cliConvertsAWholeArchive) {
  const std::string archive = kDataset + "/Tool_4_Maryland_L_2.tar.xz";
  if (!fs::exists(archive)) GTEST_SKIP() << "dataset absent: " << archive << " (CI has ../shared/datasets)";
  TempDir dir;
  const std::string out = dir.file("out");
  ASSERT_EQ(run(kGripforce + " import mrdlab '" + archive + "' -o '" + out + "' --torque sensor >/dev/null"),
            0);
  std::size_t logs = 0, csvs = 0;
  for (const auto& e : fs::directory_iterator(out)) {
    const std::string name = e.path().filename().string();
    if (name.size() > 4 && name.compare(name.size() - 4, 4, ".log") == 0) ++logs;
    if (name.find(".log.truth.csv") != std::string::npos) ++csvs;
  }
  EXPECT_EQ(logs, 20u);
  EXPECT_EQ(csvs, 20u);
  // The output directory holds the logs and their truth files only.
  EXPECT_EQ(logs + csvs,
            static_cast<std::size_t>(std::distance(fs::directory_iterator(out), fs::directory_iterator{})));
}

namespace {

const std::string kRows = "0.000,1,1,0.1,1,1,0.4,0.1,1,0\n0.001,1,1,0.1,1,1,0.4,0.1,1,0\n";

/// Runs the CLI; returns its exit code and puts its stderr into *err.
int runCapturingStderr(const std::string& args, const TempDir& dir, std::string* err) {
  const std::string err_file = dir.file("stderr.txt");
  const int rc = run(kGripforce + " import mrdlab " + args + " >/dev/null 2>'" + err_file + "'");
  std::ifstream in(err_file);
  err->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  fs::remove(err_file);
  return rc;
}

}  // namespace

TEST(MrdlabImport, cliRefusesTwoRunsThatWouldWriteTheSameLogNamingBoth) {
  TempDir dir;
  fs::create_directory(dir.file("in"));
  writeFile(dir.file("in/01.TXT"), kHeader + kRows);
  writeFile(dir.file("in/01.txt"), kHeader + kRows);
  std::string err;
  EXPECT_EQ(runCapturingStderr("--jaw left '" + dir.file("in") + "' -o '" + dir.file("out") + "'", dir, &err),
            2);
  EXPECT_NE(err.find("in/01.TXT and "), std::string::npos) << err;
  EXPECT_NE(err.find("in/01.txt would both be written to"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir.file("out")));  // refused before anything is written

  // Two folders of one name in an archive (a/Tool and b/Tool both become Tool_01.log).
  fs::create_directories(dir.file("tree/a/Tool"));
  fs::create_directories(dir.file("tree/b/Tool"));
  fs::create_directories(dir.file("tree/c/Other"));
  writeFile(dir.file("tree/a/Tool/01.TXT"), kHeader + kRows);
  writeFile(dir.file("tree/b/Tool/01.TXT"), kHeader + kRows);
  writeFile(dir.file("tree/c/Other/01.TXT"), kHeader + kRows);
  ASSERT_EQ(run("tar -cJf '" + dir.file("t.tar.xz") + "' -C '" + dir.file("tree") + "' a b c"), 0);
  EXPECT_EQ(
      runCapturingStderr("--jaw left '" + dir.file("t.tar.xz") + "' -o '" + dir.file("out") + "'", dir, &err),
      2);
  EXPECT_NE(err.find("t.tar.xz:a/Tool/01.TXT and " + dir.file("t.tar.xz") +
                     ":b/Tool/01.TXT would both be "
                     "written to " +
                     dir.file("out") + "/Tool_01.log"),
            std::string::npos)
      << err;
  EXPECT_FALSE(fs::exists(dir.file("out")));
  // Without the duplicate the same archive converts: the refusal was for the collision only.
  fs::remove_all(dir.file("tree/b"));
  ASSERT_EQ(run("tar -cJf '" + dir.file("t.tar.xz") + "' -C '" + dir.file("tree") + "' a c"), 0);
  EXPECT_EQ(
      runCapturingStderr("--jaw left '" + dir.file("t.tar.xz") + "' -o '" + dir.file("out") + "'", dir, &err),
      0)
      << err;
  EXPECT_TRUE(fs::exists(dir.file("out/Tool_01.log")));
  EXPECT_TRUE(fs::exists(dir.file("out/Other_01.log")));
}

TEST(MrdlabImport, cliRefusesSymbolicLinksInAFolderOrArchiveWithoutFollowingThem) {
  TempDir dir;
  // The link's target looks like a run whose first line is a secret: it must never be read or printed.
  writeFile(dir.file("secret.TXT"), "%SECRET-LINE\n" + kRows);
  for (const std::string link_name : {"02.TXT", "notes.md"}) {
    fs::remove_all(dir.file("tree"));
    fs::create_directories(dir.file("tree/Tool"));
    writeFile(dir.file("tree/Tool/01.TXT"), kHeader + kRows);
    fs::create_symlink(dir.file("secret.TXT"), dir.file("tree/Tool/" + link_name));
    std::string err;
    EXPECT_EQ(runCapturingStderr("'" + dir.file("tree") + "' -o '" + dir.file("out") + "'", dir, &err), 2);
    EXPECT_NE(err.find("tree/Tool/" + link_name + ": is a symbolic link"), std::string::npos) << err;
    EXPECT_EQ(err.find("SECRET"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir.file("out")));

    ASSERT_EQ(run("tar -cJf '" + dir.file("t.tar.xz") + "' -C '" + dir.file("tree") + "' Tool"), 0);
    EXPECT_EQ(runCapturingStderr("'" + dir.file("t.tar.xz") + "' -o '" + dir.file("out") + "'", dir, &err),
              2);
    EXPECT_NE(err.find("t.tar.xz:Tool/" + link_name + ": is a symbolic link"), std::string::npos) << err;
    EXPECT_EQ(err.find("SECRET"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir.file("out")));
  }
  // listRuns itself never takes a link for a run.
  EXPECT_EQ(mrdlab::listRuns(dir.file("tree/Tool")), std::vector<std::string>{dir.file("tree/Tool/01.TXT")});
}

TEST(MrdlabImport, failedWriteKeepsTheOldLogAndCsv) {
  TempDir dir;
  std::string rows;  // 100 cycles: 500 log lines, ~20 KiB
  for (int i = 0; i < 100; ++i)
    rows += "0." + std::to_string(100 + i).substr(0, 3) + ",1,1,0.1,1,1,0.4,0.1,1,0\n";
  writeFile(dir.file("01.TXT"), kHeader + rows);
  writeFile(dir.file("o.log"), "old log\n");
  writeFile(dir.file("o.log.truth.csv"), "old csv\n");
  // A full disk: the shell's file-size limit (1 KiB) with SIGXFSZ ignored makes the writes fail (EFBIG).
  EXPECT_EQ(run("bash -c \"trap '' XFSZ; ulimit -f 1; exec " + kGripforce + " import mrdlab --jaw left '" +
                dir.file("01.TXT") + "' -o '" + dir.file("o.log") + "'\" >/dev/null 2>&1"),
            2);
  std::ifstream log(dir.file("o.log")), csv(dir.file("o.log.truth.csv"));
  std::string line;
  std::getline(log, line);
  EXPECT_EQ(line, "old log");
  std::getline(csv, line);
  EXPECT_EQ(line, "old csv");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator{}), 3);  // no temporary
}

TEST(MrdlabImport, timeBeyondTheLogClockIsAnErrorNamingTheLineNotAnOverflow) {
  TempDir dir;
  // 1e13 s: start + time in µs would overflow int64 (UBSan: signed overflow in writeRunLog).
  writeFile(dir.file("01.TXT"), kHeader + "0.000,1,1,0.1,1,1,0.4,0.1,1,0\n1e13,1,1,0.1,1,1,0.4,0.1,1,0\n");
  try {
    (void)mrdlab::writeRunLog(mrdlab::readRun(dir.file("01.TXT")), {}, dir.file("o.log"));
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("01.TXT:5: time 1e+13 s is outside 0 .. "), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(dir.file("o.log")));
}

namespace {

// A left-jaw run with every column varying (the bench's signs: jaw torque negative under the resistive load).
const std::string kLeftRows =
    "0.000,100.00,2000.00,0.100,800.00,-1000.00,0.40,0.05,1259.00,0.50\n"
    "0.001,110.00,2100.00,0.120,801.00,-1200.00,0.40,0.06,1258.00,0.60\n"
    "0.002,-120.00,-2200.00,-0.140,802.00,-1400.00,0.40,-0.07,1253.00,-0.70\n"
    "0.003,-300.00,500.00,0.030,-805.00,-30.00,0.40,-0.01,-1250.00,0.00\n";

/// The run a right-jaw recording of the same motion is: every column but time negated, exactly what
/// upstream's RAL-2018/compileData.m undoes for a right jaw ("Flip pretty much everything").
std::string mirrored(const std::string& rows) {
  std::string out;
  std::size_t start = 0;
  while (start < rows.size()) {
    const std::size_t end = rows.find('\n', start);
    const std::string line = rows.substr(start, end - start);
    std::size_t field_start = 0;
    for (int column = 0; field_start <= line.size(); ++column) {
      const std::size_t comma = std::min(line.find(',', field_start), line.size());
      std::string field = line.substr(field_start, comma - field_start);
      if (column > 0) field = field.front() == '-' ? field.substr(1) : "-" + field;
      out += (column > 0 ? "," : "") + field;
      field_start = comma + 1;
    }
    out += '\n';
    start = end + 1;
  }
  return out;
}

std::vector<std::vector<std::string>> readCsv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> fields;
    std::size_t start = 0;
    while (true) {
      const std::size_t comma = line.find(',', start);
      fields.push_back(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    rows.push_back(fields);
  }
  return rows;
}

/// The left jaw (side 0) or right jaw (side 1) of a decoded log: its drive's frames and its sensor force.
struct JawTrace {
  std::vector<drv::MotorFeedback> drive;  ///< the jaw's own motor frame per cycle
  std::vector<drv::MotorFeedback> other;  ///< the other jaw's motor frame per cycle
  std::vector<double> force_n;            ///< 0x300, this jaw's field
  std::vector<double> other_force_n;      ///< 0x300, the other jaw's field
  std::vector<std::int64_t> time_us;      ///< the sensor frame's time
};

JawTrace traceOf(const std::string& log, std::size_t side) {
  const drv::Codec codec;
  const std::size_t motor = codec.config().instrument.jaw_motor[side];
  const std::size_t other = codec.config().instrument.jaw_motor[1 - side];
  JawTrace t;
  const auto records = drv::readCandumpLog(log);
  for (std::size_t k = 0; k + 5 <= records.size(); k += 5) {
    drv::MotorFeedback a, b;
    EXPECT_EQ(codec.decodeMotor(records[k + motor].frame, a), drv::DecodeStatus::kOk);
    EXPECT_EQ(codec.decodeMotor(records[k + other].frame, b), drv::DecodeStatus::kOk);
    drv::SensorForce f;
    EXPECT_EQ(codec.decodeSensor(records[k + 4].frame, f), drv::DecodeStatus::kOk);
    t.drive.push_back(a);
    t.other.push_back(b);
    t.force_n.push_back(f.force_n[side]);
    t.other_force_n.push_back(f.force_n[1 - side]);
    t.time_us.push_back(records[k + 4].frame.time_us);
  }
  return t;
}

}  // namespace

TEST(MrdlabImport, mirroredRightJawRunImportsLikeTheLeftRunOnTheRightJawFields) {
  TempDir dir;
  fs::create_directory(dir.file("left"));
  fs::create_directory(dir.file("right"));
  writeFile(dir.file("left/12.TXT"), kHeader + kLeftRows);
  writeFile(dir.file("right/12.TXT"), kHeader + mirrored(kLeftRows));
  for (const std::string torque : {"current", "command", "sensor"}) {
    SCOPED_TRACE(torque);
    std::string err;
    ASSERT_EQ(runCapturingStderr("--jaw left --torque " + torque + " '" + dir.file("left/12.TXT") + "' -o '" +
                                     dir.file("l.log") + "'",
                                 dir, &err),
              0)
        << err;
    ASSERT_EQ(runCapturingStderr("--jaw right --torque " + torque + " '" + dir.file("right/12.TXT") +
                                     "' -o '" + dir.file("r.log") + "'",
                                 dir, &err),
              0)
        << err;
    const JawTrace l = traceOf(dir.file("l.log"), 0);
    const JawTrace r = traceOf(dir.file("r.log"), 1);
    ASSERT_EQ(l.drive.size(), 4u);
    ASSERT_EQ(r.drive.size(), 4u);
    for (std::size_t k = 0; k < 4; ++k) {
      // The right jaw's motor (3, 0x113) and force field carry exactly what the left run gives the left jaw.
      EXPECT_EQ(r.drive[k].motor, 3u);
      EXPECT_EQ(r.drive[k].status, drv::motor_status::kEnabled);
      EXPECT_EQ(r.drive[k].sequence, l.drive[k].sequence);
      EXPECT_EQ(r.drive[k].position_rad, l.drive[k].position_rad) << "cycle " << k;
      EXPECT_EQ(r.drive[k].torque_nm, l.drive[k].torque_nm) << "cycle " << k;
      EXPECT_EQ(r.force_n[k], l.force_n[k]) << "cycle " << k;
      EXPECT_EQ(r.time_us[k], l.time_us[k]);
      // The left jaw is then absent, as the right one is for a left run.
      EXPECT_EQ(r.other[k].status, 0);
      EXPECT_EQ(r.other[k].position_rad, 0.0);
      EXPECT_EQ(r.other[k].torque_nm, 0.0);
      EXPECT_EQ(r.other_force_n[k], 0.0);
      EXPECT_EQ(l.other[k].status, 0);
    }
    EXPECT_GT(r.force_n[0], 3.9) << "the resistive load reads as a positive grip force: 1000 counts / 10 mm";
    EXPECT_NEAR(r.drive[0].position_rad, 100 * 0.00076699, 0.6e-6) << "mirrored back: +100 counts";

    // The truth CSV: the same numbers under the right jaw's names; the left truth NaN.
    const auto lc = readCsv(dir.file("l.log.truth.csv"));
    const auto rc = readCsv(dir.file("r.log.truth.csv"));
    ASSERT_EQ(lc.size(), 5u);
    ASSERT_EQ(rc.size(), 5u);
    ASSERT_EQ(rc[0].size(), 12u);
    EXPECT_EQ(rc[0][2], "q_m_jaw_r_rad");
    EXPECT_EQ(rc[0][3], "tau_jaw_r_nm");
    EXPECT_EQ(rc[0][7], "jaw_r_rad");
    EXPECT_EQ(rc[0][9], "force_true_l_n");
    EXPECT_EQ(rc[0][10], "force_true_r_n");
    for (std::size_t k = 1; k < 5; ++k) {
      EXPECT_EQ(rc[k][10], lc[k][9]) << "right truth = left truth, row " << k;
      EXPECT_EQ(rc[k][9], "nan");
      EXPECT_EQ(lc[k][10], "nan");
      for (std::size_t c = 0; c < 9; ++c) EXPECT_EQ(rc[k][c], lc[k][c]) << "row " << k << " column " << c;
      // The load command is written as recorded (a level, positive in upstream's left and right folders).
      EXPECT_EQ(rc[k][11], "-0.4");
      EXPECT_EQ(lc[k][11], "0.4");
    }
  }
  // Without the mirror (the old behaviour: a right-jaw run imported as a left one) every sign is wrong.
  std::string err;
  ASSERT_EQ(runCapturingStderr("--jaw left '" + dir.file("right/12.TXT") + "' -o '" + dir.file("w.log") + "'",
                               dir, &err),
            0);
  const JawTrace w = traceOf(dir.file("w.log"), 0);
  const JawTrace l = traceOf(dir.file("l.log"), 0);
  EXPECT_EQ(w.force_n[0], -l.force_n[0]);
  EXPECT_LT(w.force_n[0], 0.0);
}

TEST(MrdlabImport, jawFromNameNeedsExactlyOneLeftOrRightPart) {
  using mrdlab::Jaw;
  EXPECT_EQ(mrdlab::jawFromName("Tool_4_Maryland_L_2"), Jaw::kLeft);
  EXPECT_EQ(mrdlab::jawFromName("Tool_4_Maryland_L_Pitch_1"), Jaw::kLeft);
  EXPECT_EQ(mrdlab::jawFromName("Tool_4_Maryland_R_5"), Jaw::kRight);
  EXPECT_EQ(mrdlab::jawFromName("Tool_4_Maryland_R_5.tar"), Jaw::kRight);
  EXPECT_EQ(mrdlab::jawFromName("bench-right jaw"), Jaw::kRight);
  EXPECT_EQ(mrdlab::jawFromName("LEFT"), Jaw::kLeft);
  EXPECT_EQ(mrdlab::jawFromName("Tool_4_Maryland_5"), std::nullopt);
  EXPECT_EQ(mrdlab::jawFromName("Lever_Roll_2"), std::nullopt) << "a part, not a letter inside a word";
  EXPECT_EQ(mrdlab::jawFromName("Tool_L_R"), std::nullopt) << "both: ambiguous";
  EXPECT_EQ(mrdlab::jawFromName(""), std::nullopt);
  EXPECT_EQ(mrdlab::jawFromHeader({"This file", "Used right spindle of tool number 5"}), Jaw::kRight);
  EXPECT_EQ(mrdlab::jawFromHeader({"Used left spindle of tool number 5"}), Jaw::kLeft);
  EXPECT_EQ(mrdlab::jawFromHeader({"torque0AverageTorque=224.67"}), std::nullopt);
}

TEST(MrdlabImport, jawAutoReadsTheFolderOrArchiveNameAndRefusesAnAmbiguousOne) {
  TempDir dir;
  fs::create_directories(dir.file("tree/Tool_4_Maryland_L_2"));
  fs::create_directories(dir.file("tree/Tool_4_Maryland_R_5"));
  writeFile(dir.file("tree/Tool_4_Maryland_L_2/12.TXT"), kHeader + kLeftRows);
  writeFile(dir.file("tree/Tool_4_Maryland_R_5/12.TXT"), kHeader + mirrored(kLeftRows));
  std::string err;
  // A run file: its folder's name; the default is auto.
  ASSERT_EQ(
      runCapturingStderr(
          "'" + dir.file("tree/Tool_4_Maryland_R_5/12.TXT") + "' -o '" + dir.file("r.log") + "'", dir, &err),
      0)
      << err;
  ASSERT_EQ(runCapturingStderr("--jaw auto '" + dir.file("tree/Tool_4_Maryland_L_2/12.TXT") + "' -o '" +
                                   dir.file("l.log") + "'",
                               dir, &err),
            0)
      << err;
  const JawTrace l = traceOf(dir.file("l.log"), 0);
  EXPECT_EQ(traceOf(dir.file("r.log"), 1).force_n, l.force_n);
  EXPECT_EQ(l.drive[0].status, drv::motor_status::kEnabled);
  // A folder (with a trailing '/') and an archive holding both: each folder by its own name.
  ASSERT_EQ(runCapturingStderr("'" + dir.file("tree/Tool_4_Maryland_R_5/") + "' -o '" + dir.file("fo") + "'",
                               dir, &err),
            0)
      << err;
  EXPECT_EQ(traceOf(dir.file("fo/12.log"), 1).force_n, l.force_n);
  ASSERT_EQ(run("tar -cJf '" + dir.file("both.tar.xz") + "' -C '" + dir.file("tree") +
                "' Tool_4_Maryland_L_2 Tool_4_Maryland_R_5"),
            0);
  ASSERT_EQ(runCapturingStderr("'" + dir.file("both.tar.xz") + "' -o '" + dir.file("ao") + "'", dir, &err), 0)
      << err;
  EXPECT_EQ(traceOf(dir.file("ao/Tool_4_Maryland_L_2_12.log"), 0).force_n, l.force_n);
  EXPECT_EQ(traceOf(dir.file("ao/Tool_4_Maryland_R_5_12.log"), 1).force_n, l.force_n);
  EXPECT_EQ(traceOf(dir.file("ao/Tool_4_Maryland_R_5_12.log"), 1).other[0].status, 0);
  // Runs at an archive's top level: the archive's name.
  ASSERT_EQ(run("tar -cJf '" + dir.file("Bench_R_1.tar.xz") + "' -C '" +
                dir.file("tree/Tool_4_Maryland_R_5") + "' 12.TXT"),
            0);
  ASSERT_EQ(
      runCapturingStderr("'" + dir.file("Bench_R_1.tar.xz") + "' -o '" + dir.file("to") + "'", dir, &err), 0)
      << err;
  EXPECT_EQ(traceOf(dir.file("to/12.log"), 1).force_n, l.force_n);

  // A name that says no jaw, or both: refused before anything is written, asking for --jaw.
  for (const std::string name : {"Tool_4_Maryland_5", "Bench_L_R"}) {
    fs::create_directories(dir.file("amb/" + name));
    writeFile(dir.file("amb/" + name + "/12.TXT"), kHeader + kLeftRows);
    EXPECT_EQ(runCapturingStderr("'" + dir.file("amb/" + name) + "' -o '" + dir.file("no") + "'", dir, &err),
              2);
    EXPECT_NE(err.find("--jaw auto: the name '" + name + "' does not say which jaw was recorded"),
              std::string::npos)
        << err;
    EXPECT_NE(err.find("give --jaw left or --jaw right"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir.file("no")));
    EXPECT_EQ(runCapturingStderr(
                  "'" + dir.file("amb/" + name + "/12.TXT") + "' -o '" + dir.file("no.log") + "'", dir, &err),
              2);
    EXPECT_NE(err.find("12.TXT (its folder): --jaw auto: the name '" + name + "'"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir.file("no.log")));
    EXPECT_FALSE(fs::exists(dir.file("no.log.truth.csv")));
    fs::remove_all(dir.file("amb"));
  }
}

TEST(MrdlabImport, badJawValueIsRefusedWithExitCode2) {
  TempDir dir;
  fs::create_directory(dir.file("Tool_L_1"));
  writeFile(dir.file("Tool_L_1/12.TXT"), kHeader + kLeftRows);
  for (const std::string value : {"up", "LEFT", "l", "''"}) {
    std::string err;
    EXPECT_EQ(runCapturingStderr(
                  "--jaw " + value + " '" + dir.file("Tool_L_1/12.TXT") + "' -o '" + dir.file("o.log") + "'",
                  dir, &err),
              2)
        << value;
    EXPECT_NE(err.find("--jaw"), std::string::npos) << value << ": " << err;
    EXPECT_FALSE(fs::exists(dir.file("o.log"))) << value;
  }
}

TEST(MrdlabImport, headerNamingTheOtherSpindleWarnsAndKeepsTheChosenJaw) {
  TempDir dir;
  fs::create_directory(dir.file("Tool_R_1"));
  writeFile(dir.file("Tool_R_1/12.TXT"), "%Used left spindle of tool number 5\n" + mirrored(kLeftRows));
  std::string err;
  ASSERT_EQ(
      runCapturingStderr("'" + dir.file("Tool_R_1/12.TXT") + "' -o '" + dir.file("o.log") + "'", dir, &err),
      0)
      << err;
  EXPECT_NE(err.find("warning: " + dir.file("Tool_R_1/12.TXT") +
                     ": its header says 'Used left spindle' but it is imported as the right jaw"),
            std::string::npos)
      << err;
  EXPECT_GT(traceOf(dir.file("o.log"), 1).force_n[0], 3.9);
  // The header agreeing: no warning.
  writeFile(dir.file("Tool_R_1/12.TXT"), "%Used right spindle of tool number 5\n" + mirrored(kLeftRows));
  ASSERT_EQ(
      runCapturingStderr("'" + dir.file("Tool_R_1/12.TXT") + "' -o '" + dir.file("o.log") + "'", dir, &err),
      0)
      << err;
  EXPECT_EQ(err.find("warning"), std::string::npos) << err;
}
