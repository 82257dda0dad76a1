// SPDX-License-Identifier: MIT
#include "tools/evaluation.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include "support/temp_dir.hpp"

using namespace gripforce;
using cli::EstimateRow;
using cli::TruthRow;

namespace {
EstimateRow output(std::uint8_t seq, double left, double right, std::uint8_t flags = drv::force_flags::kValid,
                   double sigma = 0.1) {
  EstimateRow r;
  r.sequence = seq;
  r.jaw[0] = drv::ForceEstimate{left, sigma, seq, flags, est::EstimatorKind::kGp2, 0};
  r.jaw[1] = drv::ForceEstimate{right, sigma, seq, flags, est::EstimatorKind::kGp2, 0};
  return r;
}

drv::CandumpRecord record(const drv::CanFrame& f) {
  drv::CandumpRecord r;
  r.frame = f;
  r.iface[0] = 'v';
  return r;
}

// A tiny estimator: force = left jaw motor position.
class PositionEstimator final : public est::Estimator {
 public:
  est::EstimatorKind kind() const override { return est::EstimatorKind::kGp2; }
  void reset() override {}
  void step(const est::CycleInput& in, est::CycleOutput& out) noexcept override {
    for (auto& j : out) j = est::JawEstimate{in.position_rad[2], 0.05, est::est_flags::kValid};
  }
  est::JawFlags skip(double) noexcept override { return {}; }
};
}  // namespace

TEST(Evaluate, tableTwoStatisticsOfKnownErrors) {
  std::vector<EstimateRow> out;
  std::vector<TruthRow> truth;
  for (int i = 0; i < 100; ++i) {
    out.push_back(output(static_cast<std::uint8_t>(i), 1.0 + 0.01 * i, 2.0));
    truth.push_back(TruthRow{static_cast<std::uint8_t>(i), {1.0, 2.0}});
  }
  const cli::Evaluation e = cli::evaluate(out, truth);
  EXPECT_EQ(e.matched, 100u);
  EXPECT_EQ(e.jaw[0].valid, 100u);
  EXPECT_NEAR(e.jaw[0].mean_n, 0.495, 1e-12);  // errors 0.00 .. 0.99
  EXPECT_NEAR(e.jaw[0].max_n, 0.99, 1e-12);
  EXPECT_NEAR(e.jaw[0].p99_n, 0.98, 1e-12);  // nearest rank: the 99th of 100
  EXPECT_NEAR(e.jaw[0].sd_n, std::sqrt((100.0 * 100.0 - 1.0) / 12.0) * 0.01, 1e-9);
  EXPECT_NEAR(e.jaw[1].max_n, 0.0, 1e-12);
  EXPECT_NEAR(e.jaw[0].within_3sigma, 31.0 / 100.0, 1e-12);  // |error| ≤ 0.3 for errors 0.00..0.30
}

TEST(WhiteNoiseSd, recoversSensorNoiseOnASmoothForceAndIgnoresContactSteps) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::vector<double> clean, noisy;
  for (int t = 0; t < 20000; ++t) {
    // A 0.5 Hz, 5 N grasp with a 3 N contact step every 2 s: smooth at 1 kHz but for the steps.
    const double f = 5.0 * std::sin(2.0 * M_PI * 0.5 * t * 1e-3) + (t % 2000 < 1000 ? 3.0 : 0.0);
    clean.push_back(f);
    noisy.push_back(f + noise(rng));
  }
  EXPECT_NEAR(cli::whiteNoiseSd(noisy), 0.05, 0.05 * 0.03);
  EXPECT_LT(cli::whiteNoiseSd(clean), 1e-4);  // a noise-free truth: σ_truth ≈ 0
  // NaN (no sensor on that jaw) splits nothing into noise; too few samples give 0.
  std::vector<double> gaps = noisy;
  for (std::size_t t = 0; t < gaps.size(); t += 7) gaps[t] = std::nan("");
  EXPECT_NEAR(cli::whiteNoiseSd(gaps), 0.05, 0.05 * 0.05);
  EXPECT_EQ(cli::whiteNoiseSd(std::vector<double>(5, 1.0)), 0.0);
  EXPECT_EQ(cli::whiteNoiseSd(std::vector<double>(100, std::nan(""))), 0.0);
}

TEST(Evaluate, coverageCombinesTheTrueForceSigmaWithTheTruthNoiseAndScoresTheOodFlag) {
  // σ_out = 0.3, truth noise 0.4: scored against 3·√(0.09 + 0.16) = 1.5 N, not 0.9 N.
  std::vector<EstimateRow> out;
  std::vector<TruthRow> truth;
  for (int i = 0; i < 100; ++i) {
    const bool ood = i % 10 == 0 || i >= 95;  // flags 10 cycles within ±3σ, and all 5 beyond it
    const double err = i < 95 ? 0.0149 * i : 2.0;
    out.push_back(output(static_cast<std::uint8_t>(i), 1.0 + err, 1.0,
                         drv::force_flags::kValid | (ood ? drv::force_flags::kOutOfDistribution : 0), 0.3));
    truth.push_back(TruthRow{static_cast<std::uint8_t>(i), {1.0, 1.0}, {0.4, 0.0}});
  }
  const cli::Evaluation e = cli::evaluate(out, truth);
  EXPECT_NEAR(e.jaw[0].within_3sigma, 0.95, 1e-12);  // 0.0149·94 = 1.40 ≤ 1.5 < 2.0
  EXPECT_EQ(e.jaw[0].beyond_3sigma, 5u);
  EXPECT_EQ(e.jaw[0].beyond_3sigma_ood, 5u);
  EXPECT_EQ(e.jaw[0].within_3sigma_ood, 10u);
  EXPECT_NEAR(e.jaw[0].oodCatchRate(), 1.0, 1e-12);
  EXPECT_NEAR(e.jaw[0].oodFalseFlagRate(), 10.0 / 95.0, 1e-12);
  EXPECT_NEAR(e.jaw[0].truth_noise_sd_n, 0.4, 1e-12);
  EXPECT_NEAR(e.jaw[1].within_3sigma, 1.0, 1e-12);  // a noise-free truth: σ_out alone
  EXPECT_EQ(e.jaw[1].oodCatchRate(), 0.0);          // nothing beyond ±3σ to catch
  EXPECT_DOUBLE_EQ(cli::scoringSigmaN(0.3, 0.4), 0.5);
}

TEST(Evaluate, invalidOutputsAreNotScoredAndNanTruthIsSkipped) {
  std::vector<EstimateRow> out{output(1, 5.0, 5.0, drv::force_flags::kStale), output(2, 1.0, 1.0)};
  std::vector<TruthRow> truth{{1, {0.0, 0.0}}, {2, {1.0, std::nan("")}}};
  const cli::Evaluation e = cli::evaluate(out, truth);
  EXPECT_EQ(e.jaw[0].invalid, 1u);
  EXPECT_EQ(e.jaw[0].valid, 1u);
  EXPECT_EQ(e.jaw[0].max_n, 0.0);
  EXPECT_EQ(e.jaw[1].valid, 0u);
  EXPECT_EQ(e.jaw[1].no_truth, 1u);
}

TEST(Evaluate, matchesBySequenceInOrderAcrossTheWrapAndGaps) {
  std::vector<TruthRow> truth;
  for (int i = 0; i < 600; ++i) truth.push_back(TruthRow{static_cast<std::uint8_t>(i), {0.001 * i, 0.0}});
  // Outputs for cycles 10, 300 (seq 44), 599 (seq 87): each matches its own lap, walking forward.
  std::vector<EstimateRow> out{output(10, 0.010, 0.0), output(44, 0.300, 0.0), output(87, 0.599, 0.0)};
  for (auto& r : out)
    r.time_us = 5'000'000 + static_cast<std::int64_t>(r.jaw[0].force_n * 1e6);  // 1 ms cycles
  const cli::Evaluation e = cli::evaluate(out, truth, 1000.0);
  EXPECT_EQ(e.matched, 3u);
  EXPECT_NEAR(e.jaw[0].max_n, 0.0, 1e-12);
}

TEST(Evaluate, outputWithoutTruthIsUnmatched) {
  const cli::Evaluation e = cli::evaluate({output(7, 0.0, 0.0)}, {TruthRow{1, {0, 0}}});
  EXPECT_EQ(e.unmatched, 1u);
  EXPECT_EQ(e.matched, 0u);
}

TEST(WriteEstimateCsv, rowPerOutputWithTheTruthItWasScoredAgainst) {
  const gripforce::test::TempDir dir;
  const std::string path = dir.file("cycles.csv");
  std::vector<EstimateRow> out{output(1, 0.5, 0.25), output(2, 1.5, 1.25, drv::force_flags::kStale),
                               output(9, 2.0, 2.0)};
  out[0].time_us = 1'000'000;
  out[1].time_us = 1'001'000;
  out[2].time_us = 1'002'000;
  const std::vector<TruthRow> truth{{1, {0.4, std::nan("")}}, {2, {1.4, 1.2}}};  // none for seq 9
  cli::writeEstimateCsv(path, out, truth, 1000.0);
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(),
            "time_us,seq,force_l_n,sigma_l_n,flags_l,force_r_n,sigma_r_n,flags_r,truth_l_n,truth_r_n\n"
            "1000000,1,0.500,0.100,1,0.250,0.100,1,0.4,\n"
            "1001000,2,1.500,0.100,2,1.250,0.100,2,1.4,1.2\n"
            "1002000,9,2.000,0.100,1,2.000,0.100,1,,\n");
  EXPECT_THROW(cli::writeEstimateCsv(dir.file("no/such/dir.csv"), out, truth, 1000.0), std::runtime_error);
}

TEST(ReadCapturedForces, pairsLeftAndRightOfOneSequenceAndCountsOrphans) {
  drv::Codec codec;
  std::vector<drv::CandumpRecord> recs;
  drv::CanFrame f;
  for (std::uint8_t s : {1, 2}) {
    (void)codec.encodeForce(drv::Jaw::kLeft, {0.5, 0.1, s, 1, est::EstimatorKind::kGp2, 0}, f);
    recs.push_back(record(f));
    (void)codec.encodeForce(drv::Jaw::kRight, {0.7, 0.1, s, 1, est::EstimatorKind::kGp2, 0}, f);
    recs.push_back(record(f));
  }
  (void)codec.encodeForce(drv::Jaw::kRight, {0.7, 0.1, 9, 1, est::EstimatorKind::kGp2, 0}, f);  // no left
  recs.push_back(record(f));
  std::uint64_t unpaired = 0;
  const auto rows = cli::readCapturedForces(recs, drv::ProtocolConfig{}, unpaired);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[1].sequence, 2);
  EXPECT_NEAR(rows[1].jaw[1].force_n, 0.7, 1e-9);
  EXPECT_EQ(unpaired, 1u);
}

TEST(ReplayOffline, runsTheDaemonCycleCodeOverALog) {
  drv::Codec codec;
  std::vector<drv::CandumpRecord> recs;
  for (int c = 0; c < 5; ++c) {
    for (std::uint8_t m = 0; m < 4; ++m) {
      if (c == 2 && m == 3) continue;  // cycle 2 is incomplete: stale
      drv::CanFrame f;
      (void)codec.encodeMotor({m, 0.1 * c, 0.0, static_cast<std::uint8_t>(c), 1}, f);
      f.time_us = 1'000'000 + c * 1000 + m * 100;
      recs.push_back(record(f));
    }
  }
  PositionEstimator e;
  const auto rows = cli::replayOffline(recs, daemon::DaemonConfig{}, &e);
  ASSERT_EQ(rows.size(), 5u);
  EXPECT_NEAR(rows[1].jaw[0].force_n, 0.1, 1e-9);
  EXPECT_EQ(rows[2].jaw[0].flags & drv::force_flags::kValid, 0);
  EXPECT_NE(rows[2].jaw[0].flags & drv::force_flags::kStale, 0);
  EXPECT_NEAR(rows[4].jaw[1].force_n, 0.4, 1e-9);
}

TEST(ReplayOffline, logTimeBeyondTheNanosecondClockIsAnErrorNotAnOverflow) {
  drv::Codec codec;
  drv::CanFrame f;
  (void)codec.encodeMotor({0, 0.1, 0.0, 1, 1}, f);
  f.time_us = 9'300'000'000'000'000;  // 9.3e9 s: time_us * 1000 would overflow int64 (UBSan: signed overflow)
  PositionEstimator e;
  try {
    (void)cli::replayOffline({record(f)}, daemon::DaemonConfig{}, &e);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& err) {
    EXPECT_NE(
        std::string(err.what()).find("a frame at log time 9.3e+09 s: beyond the offline replay's clock"),
        std::string::npos)
        << err.what();
  }
  f.time_us = cli::kMaxReplayTimeUs;  // the last accepted time replays
  EXPECT_EQ(cli::replayOffline({record(f)}, daemon::DaemonConfig{}, &e).size(), 1u);
}

TEST(ReadTruthCsv, readsTheSimulatorColumnsAndNamesBadLines) {
  const std::string path = testing::TempDir() + "/truth_" + std::to_string(::getpid()) + ".csv";
  {
    std::ofstream out(path);
    out << "time_s,seq,force_true_l_n,force_true_r_n\n0.000,255,0.5,0.25\n0.001,0,nan,1.0\n0.002,x,1,1\n";
  }
  try {
    (void)cli::readTruthCsv(path);
    FAIL() << "line 4 is malformed";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(":4: malformed number"), std::string::npos) << e.what();
  }
  {
    std::ofstream out(path);
    out << "time_s,seq,force_true_l_n,force_true_r_n\n0.000,255,0.5,0.25\n0.001,0,nan,1.0\n";
  }
  const auto rows = cli::readTruthCsv(path);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].sequence, 255);
  EXPECT_TRUE(std::isnan(rows[1].force_n[0]));
  std::remove(path.c_str());
}

namespace {
// A reference replay of `n` cycles whose left force follows `force(i)` (rounded to the frame's 1e-3 N), the
// right one a slower wave; sequence numbers wrap at 256, log times 1 ms apart.
template <typename Force>
std::vector<EstimateRow> replayOf(int n, Force force) {
  std::vector<EstimateRow> rows;
  for (int i = 0; i < n; ++i) {
    EstimateRow r = output(static_cast<std::uint8_t>(i), std::round(force(i) * 1e3) * 1e-3,
                           std::round(2.0 * std::sin(0.0011 * i) * 1e3) * 1e-3);
    r.time_us = 1'700'000'000'000'000 + std::int64_t{1000} * i;
    rows.push_back(r);
  }
  return rows;
}
double grip(int i) { return 3.0 * std::sin(0.0137 * i) + 0.7 * std::sin(0.0523 * i + 1.0); }

// Rows [begin, end) of `reference` as a capture would have them: another clock, 4 times slower (a paced
// replay), starting at `start_us`.
void appendCaptured(std::vector<EstimateRow>& capture, const std::vector<EstimateRow>& reference,
                    std::size_t begin, std::size_t end, std::int64_t start_us = 5'000'000) {
  for (std::size_t k = begin; k < end; ++k) {
    EstimateRow r = reference[k];
    r.time_us = start_us + 4 * (reference[k].time_us - reference.front().time_us);
    capture.push_back(r);
  }
}
}  // namespace

TEST(AlignCapture, lateStartIsPlacedByItsForcesAndScoredAsThoseCycles) {
  const auto reference = replayOf(3000, grip);
  std::vector<EstimateRow> capture;
  appendCaptured(capture, reference, 1000, 3000);
  const cli::CaptureAlignment a = cli::alignCapture(capture, reference);
  ASSERT_EQ(a.error, "");
  EXPECT_EQ(a.first_index, 1000);
  EXPECT_EQ(a.segments, 1u);
  EXPECT_EQ(a.agreeing, a.compared);
  EXPECT_EQ(a.compared, 4000u);
  EXPECT_LT(a.runner_up, 0.5);
  EXPECT_NEAR(a.capture_period_us, 4000.0, 1e-9);
  for (std::size_t i = 0; i < capture.size(); ++i)
    ASSERT_EQ(a.reference_index[i], static_cast<long>(1000 + i));

  // Scored through the alignment, the capture gets the figures of cycles 1000..2999 of the offline replay.
  std::vector<TruthRow> truth;
  for (int i = 0; i < 3000; ++i)
    truth.push_back(
        TruthRow{static_cast<std::uint8_t>(i), {grip(i) + 0.001 * (i % 97), 0.5 * std::cos(0.003 * i)}});
  const std::vector<long> ref_placed = cli::matchTruth(reference, truth, 1000.0);
  std::vector<long> via;
  for (const long k : a.reference_index) via.push_back(ref_placed[static_cast<std::size_t>(k)]);
  const cli::Evaluation got = cli::evaluatePlaced(capture, via, truth);
  const std::vector<EstimateRow> tail(reference.begin() + 1000, reference.end());
  const cli::Evaluation want =
      cli::evaluatePlaced(tail, std::vector<long>(ref_placed.begin() + 1000, ref_placed.end()), truth);
  EXPECT_EQ(got.matched, 2000u);
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    EXPECT_EQ(got.jaw[j].valid, 2000u);
    EXPECT_EQ(got.jaw[j].mean_n, want.jaw[j].mean_n);
    EXPECT_EQ(got.jaw[j].max_n, want.jaw[j].max_n);
    EXPECT_EQ(got.jaw[j].p99_n, want.jaw[j].p99_n);
  }
  // What the capture was scored as before: anchored at the first cycle with its sequence number (cycle 232).
  const cli::Evaluation naive = cli::evaluate(capture, truth, 4000.0);
  EXPECT_GT(std::abs(naive.jaw[0].mean_n - want.jaw[0].mean_n), 0.1);
}

TEST(AlignCapture, missingMiddleChunksArePlacedSegmentBySegment) {
  const auto reference = replayOf(4000, grip);
  std::vector<EstimateRow> capture;
  appendCaptured(capture, reference, 300, 900);
  appendCaptured(capture, reference, 1900, 2500);  // 1000 cycles lost
  appendCaptured(capture, reference, 2756, 3900);  // 256 lost: sequence step 1, only the time tells
  const cli::CaptureAlignment a = cli::alignCapture(capture, reference);
  ASSERT_EQ(a.error, "");
  EXPECT_EQ(a.segments, 3u);
  EXPECT_EQ(a.placed_segments, 3u);
  EXPECT_EQ(a.agreeing, a.compared);
  EXPECT_EQ(a.reference_index[0], 300);
  EXPECT_EQ(a.reference_index[599], 899);
  EXPECT_EQ(a.reference_index[600], 1900);
  EXPECT_EQ(a.reference_index[1200], 2756);
  EXPECT_EQ(a.reference_index.back(), 3899);
}

TEST(AlignCapture, captureOfAnotherModelOrLogIsRefused) {
  const auto reference = replayOf(3000, grip);
  const auto other = replayOf(3000, [](int i) { return grip(i) + 0.05 * std::sin(0.2 * i); });
  std::vector<EstimateRow> capture;
  appendCaptured(capture, other, 700, 2000);
  const cli::CaptureAlignment a = cli::alignCapture(capture, reference);
  EXPECT_NE(a.error.find("do not match the offline replay"), std::string::npos) << a.error;
  for (const long k : a.reference_index) ASSERT_EQ(k, -1);
}

TEST(AlignCapture, forcesRepeatingEvery256CyclesAreAmbiguous) {
  // The same force every lap of the sequence: any lap fits equally well.
  const auto reference = replayOf(3000, [](int i) { return std::sin(2.0 * M_PI * (i % 256) / 256.0); });
  std::vector<EstimateRow> capture;
  appendCaptured(capture, reference, 1024, 1500);
  for (auto& r : capture) r.jaw[1].flags = 0;  // right jaw invalid: only the repeating left one compared
  const cli::CaptureAlignment a = cli::alignCapture(capture, reference);
  EXPECT_NE(a.error.find("ambiguous"), std::string::npos) << a.error;
}

TEST(AlignCapture, tooFewValidOutputsToCompareIsRefused) {
  const auto reference = replayOf(3000, grip);
  std::vector<EstimateRow> capture;
  appendCaptured(capture, reference, 500, 2500);
  for (auto& r : capture)
    for (auto& j : r.jaw) j.flags = drv::force_flags::kStale;  // a daemon without a model: all degraded
  const cli::CaptureAlignment a = cli::alignCapture(capture, reference);
  EXPECT_NE(a.error.find("nothing to align"), std::string::npos) << a.error;
}
