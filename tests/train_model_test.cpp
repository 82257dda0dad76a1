// SPDX-License-Identifier: MIT
// tools/train_model: the training pipeline of `gripforce train` as a library call, on simulated logs.
#include "tools/train_model.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimators/gp_model_format.hpp"
#include "support/temp_dir.hpp"
#include "tools/sim/recording_writer.hpp"

namespace cli = gripforce::cli;
namespace est = gripforce::est;

namespace {

std::string simulate(const gripforce::test::TempDir& dir, const std::string& name, std::uint64_t seed,
                     double duration_s, cli::sim::Scenario scenario = cli::sim::Scenario::kGrip,
                     double force_noise_sd_n = 0.05) {
  cli::sim::SimConfig cfg;
  cfg.seed = seed;
  cfg.duration_s = duration_s;
  cfg.scenario = scenario;
  cfg.measurement.force_noise_sd_n = force_noise_sd_n;
  if (force_noise_sd_n == 0.0) cfg.measurement.force_spike_probability = 0.0;
  cli::sim::RecordingOptions ro;
  ro.log_path = dir.file(name);
  cli::sim::RecordingStats stats;
  std::string error;
  EXPECT_TRUE(cli::sim::writeRecording(cfg, ro, stats, error)) << error;
  return ro.log_path;
}

cli::TrainModelOptions paperOptions() {
  cli::TrainModelOptions o;
  o.hyper = cli::HyperSearch::kPaper;
  o.max_points = 40;
  o.instrument = "test tool";
  o.tool_version = "9.9.9-test";
  o.created_unix_s = 1'800'000'000;
  return o;
}

std::string errorOf(const cli::TrainingInput& in, const cli::TrainModelOptions& o) {
  try {
    (void)cli::trainGpModel(in, o);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "no std::invalid_argument";
}

}  // namespace

TEST(TrainGpModel, poolsLogsSubsetsReportsAndRecordsProvenanceDeterministically) {
  const gripforce::test::TempDir dir("gripforce_train_model_test");
  const cli::TrainingInput in =
      cli::readTrainingInput({simulate(dir, "a.log", 1, 6.0), simulate(dir, "b.log", 2, 4.0)});
  std::vector<std::string> live;
  cli::TrainModelHooks hooks;
  hooks.report = [&](const std::string& line) { live.push_back(line); };
  const cli::TrainedModel t = cli::trainGpModel(in, paperOptions(), hooks);

  EXPECT_EQ(t.decimate, 100u);  // 1 ms cycles to the seed's 10 Hz
  EXPECT_EQ(t.model.features.kind, est::EstimatorKind::kGp2);
  EXPECT_TRUE(t.model.features.coupling_compensation);  // default: coupling fitted
  EXPECT_DOUBLE_EQ(t.model.features.velocity.sample_period_s, in.logs.period_s);
  for (const est::GpJawModel& m : t.model.jaws) {
    EXPECT_EQ(m.size(), 40u);  // 100 pooled samples, farthest-point subset to max_points
    EXPECT_DOUBLE_EQ(m.hyper.signal_sd, est::paperHyper(2).signal_sd);
  }
  const est::GpProvenance& p = t.model.provenance;
  EXPECT_EQ(p.created_unix_s, 1'800'000'000);
  EXPECT_EQ(p.tool_version, "9.9.9-test");
  EXPECT_EQ(p.instrument, "test tool");
  EXPECT_EQ(p.source_name, "2 logs: a.log, b.log");
  std::vector<std::uint8_t> digests(in.digests[0].begin(), in.digests[0].end());
  digests.insert(digests.end(), in.digests[1].begin(), in.digests[1].end());
  EXPECT_EQ(p.source_sha256, cli::sha256(digests.data(), digests.size()));

  // Per log, pooled (live, before the search), summary, per jaw (+ σ calibration, points per log), source
  // digest.
  ASSERT_EQ(t.report.size(), 11u);
  EXPECT_EQ(t.dataset_lines, 3u);
  EXPECT_EQ(live, std::vector<std::string>(t.report.begin(), t.report.begin() + 3));
  EXPECT_EQ(t.report[0].rfind("train: " + in.paths[0] + ": 30000 frames, 6000 complete cycles", 0), 0u)
      << t.report[0];
  EXPECT_NE(t.report[0].find("; 60 samples"), std::string::npos) << t.report[0];
  EXPECT_EQ(t.report[2],
            "train: pooled 100 samples from 2 logs (10000 labelled cycles, decimation 100 per log)");
  EXPECT_EQ(t.report[3].rfind(
                "train: gp2, 2 inputs (q_m_minus_c_q_wrist_rad, tau_nm), decimation 100, hyperparameters "
                "paper",
                0),
            0u)
      << t.report[3];
  EXPECT_EQ(t.report[4].rfind("  left  N=40  l=(1.2, 1.2)  sigma_f=0.3  sigma_n=0.6", 0), 0u) << t.report[4];
  EXPECT_EQ(t.report[5].rfind("        sigma of the true force: kappa=", 0), 0u) << t.report[5];
  EXPECT_NE(t.report[5].find(" points), sensor noise "), std::string::npos) << t.report[5];
  EXPECT_EQ(t.report[6].rfind("        training points per log: a.log ", 0), 0u) << t.report[6];
  EXPECT_EQ(t.report[10].rfind("train: source SHA-256 " + cli::toHex(p.source_sha256), 0), 0u)
      << t.report[10];
  EXPECT_TRUE(t.warnings.empty());

  const cli::TrainedModel again = cli::trainGpModel(in, paperOptions());
  EXPECT_EQ(est::serialiseGpModel(again.model), est::serialiseGpModel(t.model));
  EXPECT_EQ(again.report, t.report);
}

TEST(TrainGpModel, setsTheRequestedFeaturesAndSearchesWithProgress) {
  const gripforce::test::TempDir dir("gripforce_train_model_test");
  const cli::TrainingInput in = cli::readTrainingInput({simulate(dir, "a.log", 3, 6.0)});
  cli::TrainModelOptions o = paperOptions();
  o.kind = est::EstimatorKind::kGp3;
  o.coupling = cli::CouplingMode::kFixed;
  o.coupling_rad_rad = 0.8;
  o.wrist_input = true;
  o.hyper = cli::HyperSearch::kCrossValidate;
  std::vector<std::size_t> progress_jaws;
  cli::TrainModelHooks hooks;
  hooks.progress = [&](std::size_t jaw, const est::GpTrainProgress&) { progress_jaws.push_back(jaw); };
  const cli::TrainedModel t = cli::trainGpModel(in, o, hooks);
  const est::GpFeatureConfig& f = t.model.features;
  EXPECT_EQ(f.kind, est::EstimatorKind::kGp3);
  EXPECT_TRUE(f.coupling_compensation);
  EXPECT_EQ(f.coupling_rad_rad[0], 0.8);
  EXPECT_EQ(f.coupling_rad_rad[1], 0.8);
  EXPECT_TRUE(f.wrist_input);
  EXPECT_EQ(t.model.jaws[0].dims, 4u);
  EXPECT_EQ(t.model.provenance.source_name, "a.log");
  EXPECT_EQ(t.model.provenance.source_sha256, in.digests[0]);
  ASSERT_FALSE(progress_jaws.empty());
  EXPECT_EQ(progress_jaws.front(), 0u);
  EXPECT_EQ(progress_jaws.back(), 1u);
  EXPECT_EQ(t.report.size(), 6u);  // one log: no pooled, per-log or source lines
  EXPECT_NE(t.report[1].find("hyperparameters cv"), std::string::npos) << t.report[1];

  o.coupling = cli::CouplingMode::kNone;
  o.hyper = cli::HyperSearch::kPaper;
  EXPECT_FALSE(cli::trainGpModel(in, o).model.features.coupling_compensation);
}

TEST(TrainGpModel, refusesTheSameLogTwiceTooFewSamplesAndBadOptions) {
  const gripforce::test::TempDir dir("gripforce_train_model_test");
  const std::string a = simulate(dir, "a.log", 4, 3.0);
  const cli::TrainingInput twice = cli::readTrainingInput({a, a});
  EXPECT_NE(errorOf(twice, paperOptions()).find(a + ": same content as " + a + " (SHA-256 "),
            std::string::npos)
      << errorOf(twice, paperOptions());
  const cli::TrainingInput in = cli::readTrainingInput({a});
  cli::TrainModelOptions o = paperOptions();
  o.decimate = 100000;
  EXPECT_EQ(errorOf(in, o), "only 1 samples after decimation by 100000");
  o = paperOptions();
  o.max_points = est::kGpMaxPoints + 1;
  EXPECT_NE(errorOf(in, o).find("max points"), std::string::npos);
  o = paperOptions();
  o.kind = est::EstimatorKind::kDynamicUkf;
  EXPECT_NE(errorOf(in, o).find("GP2 or GP3"), std::string::npos);
  o = paperOptions();
  o.coupling = cli::CouplingMode::kFixed;
  o.coupling_rad_rad = std::nan("");
  EXPECT_NE(errorOf(in, o).find("finite"), std::string::npos);
}

TEST(TrainGpModel, warnsAboutAJawWhoseMeasuredForceIsConstant) {
  const gripforce::test::TempDir dir("gripforce_train_model_test");
  const cli::TrainingInput in =
      cli::readTrainingInput({simulate(dir, "free.log", 5, 3.0, cli::sim::Scenario::kFree, 0.0)});
  std::vector<std::string> live;
  cli::TrainModelHooks hooks;
  hooks.warning = [&](const std::string& w) { live.push_back(w); };
  const cli::TrainedModel t = cli::trainGpModel(in, paperOptions(), hooks);
  ASSERT_EQ(t.warnings.size(), 2u);
  EXPECT_EQ(live, t.warnings);
  EXPECT_EQ(t.warnings[0],
            "left jaw: every measured force is 0 N (no sensor on this jaw?); its model predicts that "
            "constant");
}

TEST(TrainBestGpModel, writesTheCandidateWithTheLowerBlockedCvScoreAndPrintsTheScoresOfADirectCall) {
  // The wrist moves (the simulator's default): GP3's velocity input carries what q_m and τ do not.
  const gripforce::test::TempDir dir("gripforce_train_model_test");
  const cli::TrainingInput in = cli::readTrainingInput({simulate(dir, "a.log", 7, 8.0)});
  cli::TrainModelOptions o = paperOptions();
  o.hyper = cli::HyperSearch::kCrossValidate;
  o.max_points = 80;
  std::vector<std::string> live, warnings;
  cli::TrainModelHooks hooks;
  hooks.report = [&](const std::string& line) { live.push_back(line); };
  hooks.warning = [&](const std::string& line) { warnings.push_back(line); };
  const cli::TrainedModel t = cli::trainBestGpModel(in, o, hooks);

  // The same candidates trained and scored directly.
  std::array<cli::TrainedModel, 2> direct;
  std::array<double, 2> sum_n{};
  for (std::size_t i = 0; i < 2; ++i) {
    cli::TrainModelOptions c = o;
    c.kind = i == 0 ? est::EstimatorKind::kGp2 : est::EstimatorKind::kGp3;
    direct[i] = cli::trainGpModel(in, c);
    for (std::size_t j = 0; j < est::kJaws; ++j) {
      const double rmse_n = est::blockedCvRmseN(direct[i].model.jaws[j], est::GpTrainConfig{}.cv_folds);
      sum_n[i] += rmse_n;
      char want[160];
      std::snprintf(want, sizeof want,
                    "train: auto: %s %-5s jaw  blocked-CV RMSE %.4f N  (5 contiguous folds",
                    i == 0 ? "gp2" : "gp3", j == 0 ? "left" : "right", rmse_n);
      EXPECT_EQ(t.report[t.report.size() - 5 + 2 * i + j].rfind(want, 0), 0u)
          << t.report[t.report.size() - 5 + 2 * i + j] << "\nwant " << want;
    }
  }
  EXPECT_LT(sum_n[1], (1.0 - cli::kAutoGp3Margin) * sum_n[0]);  // this recording: GP3 by far
  const std::size_t chosen = sum_n[1] < (1.0 - cli::kAutoGp3Margin) * sum_n[0] ? 1 : 0;
  EXPECT_EQ(t.model.features.kind, direct[chosen].model.features.kind);
  EXPECT_EQ(est::serialiseGpModel(t.model), est::serialiseGpModel(direct[chosen].model));
  EXPECT_EQ(t.report.back().rfind(chosen == 1 ? "train: auto: chose gp3: blocked-CV RMSE over both jaws "
                                              : "train: auto: chose gp2: ",
                                  0),
            0u)
      << t.report.back();
  // The training-set lines once, then the chosen model's summary, then the scores and the choice.
  EXPECT_EQ(live, std::vector<std::string>(t.report.begin(), t.report.begin() + t.dataset_lines));
  EXPECT_EQ(std::vector<std::string>(t.report.begin(), t.report.end() - 5), direct[chosen].report);
  EXPECT_TRUE(warnings.empty());

  // --hyper paper: the comparison is still the blocked CV of the final (here the paper's) hyperparameters.
  o.hyper = cli::HyperSearch::kPaper;
  const cli::TrainedModel p = cli::trainBestGpModel(in, o);
  cli::TrainModelOptions gp3 = o;
  gp3.kind = est::EstimatorKind::kGp3;
  const double paper_gp3_left_n =
      est::blockedCvRmseN(cli::trainGpModel(in, gp3).model.jaws[0], est::GpTrainConfig{}.cv_folds);
  char want[96];
  std::snprintf(want, sizeof want, "train: auto: gp3 left  jaw  blocked-CV RMSE %.4f N", paper_gp3_left_n);
  EXPECT_EQ(p.report[p.report.size() - 3].rfind(want, 0), 0u) << p.report[p.report.size() - 3];
}

TEST(ChooseEstimator, goesToGp2WithinTheMarginAndCountsOnlyJawsWithAMeasuredForce) {
  cli::EstimatorScore gp2, gp3;
  gp3.kind = est::EstimatorKind::kGp3;
  gp2.cv_rmse_n = {0.50, 0.50};
  gp2.votes = gp3.votes = {true, true};
  gp3.cv_rmse_n = {0.495, 0.495};  // 1 % lower: a tie
  cli::EstimatorChoice c = cli::chooseEstimator(gp2, gp3);
  EXPECT_EQ(c.kind, est::EstimatorKind::kGp2);
  EXPECT_DOUBLE_EQ(c.gp2_n, 1.0);
  EXPECT_DOUBLE_EQ(c.gp3_n, 0.99);
  EXPECT_EQ(c.reason,
            "train: auto: chose gp2: gp3's blocked-CV RMSE over both jaws 0.9900 N is only 1.0 % below gp2's "
            "1.0000 N, within the 2 % margin that goes to gp2 (fewer inputs)");
  gp3.cv_rmse_n = {0.485, 0.485};  // 3 % lower
  c = cli::chooseEstimator(gp2, gp3);
  EXPECT_EQ(c.kind, est::EstimatorKind::kGp3);
  EXPECT_EQ(
      c.reason,
      "train: auto: chose gp3: blocked-CV RMSE over both jaws 0.9700 N against gp2's 1.0000 N, 3.0 % lower "
      "(more than the 2 % margin gp3 must beat)");
  gp3.cv_rmse_n = {0.60, 0.45};  // GP3 worse on the left, better on the right: the sum decides
  EXPECT_EQ(cli::chooseEstimator(gp2, gp3).kind, est::EstimatorKind::kGp2);
  // A jaw without a sensor does not vote, however its scores compare.
  gp2.votes[0] = gp3.votes[0] = false;
  c = cli::chooseEstimator(gp2, gp3);
  EXPECT_EQ(c.kind, est::EstimatorKind::kGp3);
  EXPECT_DOUBLE_EQ(c.gp2_n, 0.50);
  EXPECT_NE(c.reason.find("over the one jaw with a measured force 0.4500 N"), std::string::npos) << c.reason;
  gp2.cv_rmse_n[1] = 0.40;
  c = cli::chooseEstimator(gp2, gp3);
  EXPECT_EQ(c.kind, est::EstimatorKind::kGp2);
  EXPECT_EQ(c.reason,
            "train: auto: chose gp2: blocked-CV RMSE over the one jaw with a measured force 0.4000 N against "
            "gp3's 0.4500 N, 11.1 % lower");
  gp2.votes[1] = gp3.votes[1] = false;
  EXPECT_EQ(cli::chooseEstimator(gp2, gp3).kind, est::EstimatorKind::kGp2);
  // A failed GP3 score (+inf) never wins.
  gp2.votes = gp3.votes = {true, true};
  gp3.cv_rmse_n = {std::numeric_limits<double>::infinity(), 0.1};  // blockedCv: K not positive definite
  EXPECT_EQ(cli::chooseEstimator(gp2, gp3).kind, est::EstimatorKind::kGp2);
}

TEST(TrainBestGpModel, warnsOnceAndKeepsGp2WhenNoJawHasAMeasuredForce) {
  const gripforce::test::TempDir dir("gripforce_train_model_test");
  const cli::TrainingInput in =
      cli::readTrainingInput({simulate(dir, "free.log", 5, 3.0, cli::sim::Scenario::kFree, 0.0)});
  std::vector<std::string> live;
  cli::TrainModelHooks hooks;
  hooks.warning = [&](const std::string& w) { live.push_back(w); };
  const cli::TrainedModel t = cli::trainBestGpModel(in, paperOptions(), hooks);
  EXPECT_EQ(live.size(), 2u);  // one per jaw, not one per jaw and candidate
  EXPECT_EQ(t.model.features.kind, est::EstimatorKind::kGp2);
  EXPECT_NE(t.report[t.report.size() - 2].find(", no measured force: does not vote"), std::string::npos)
      << t.report[t.report.size() - 2];
  EXPECT_EQ(t.report.back(),
            "train: auto: chose gp2: no jaw has a measured force to compare the candidates by");
}
