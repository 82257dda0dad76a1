// SPDX-License-Identifier: MIT
#include "tools/evaluation.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "daemon/cycle_engine.hpp"
#include "drivers/output_file.hpp"
#include "estimators/gp_train.hpp"

namespace gripforce::cli {
namespace {

EstimateRow rowOf(const daemon::rt::ForceFrames& frames, const drv::Codec& codec, std::int64_t time_us) {
  EstimateRow row;
  row.frames = frames;
  row.time_us = time_us;
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    drv::Jaw jaw{};
    (void)codec.decodeForce(frames[j], jaw, row.jaw[j]);
  }
  row.sequence = row.jaw[0].sequence;
  return row;
}

}  // namespace

namespace {

// Forwards every call to the estimator it wraps and keeps the input of the last step(): the outputs stay the
// same, and the replay learns what each estimated cycle's input was.
class InputRecorder final : public est::Estimator {
 public:
  explicit InputRecorder(est::Estimator& inner) : inner_(inner) {}
  [[nodiscard]] est::EstimatorKind kind() const override { return inner_.kind(); }
  void reset() override { inner_.reset(); }
  void step(const est::CycleInput& in, est::CycleOutput& out) noexcept override {
    last_.estimated = true;
    last_.input = in;
    inner_.step(in, out);
  }
  [[nodiscard]] est::JawFlags skip(double dt_s) noexcept override { return inner_.skip(dt_s); }
  [[nodiscard]] const est::SessionOffsetStatus* sessionOffset() const noexcept override {
    return inner_.sessionOffset();
  }
  /// The input since the previous take(), then forgets it.
  CycleInputRow take() {
    const CycleInputRow r = last_;
    last_ = CycleInputRow{};
    return r;
  }

 private:
  est::Estimator& inner_;
  CycleInputRow last_{};
};

}  // namespace

std::vector<EstimateRow> replayOffline(const std::vector<drv::CandumpRecord>& records,
                                       const daemon::DaemonConfig& config, est::Estimator* estimator,
                                       std::vector<CycleInputRow>* inputs) {
  // The daemon's engine with the log's times for the clock; no send time, so no overrun (bit5) and latency 0.
  daemon::rt::CycleEngine engine(config);
  std::optional<InputRecorder> recorder;
  if (inputs != nullptr && estimator != nullptr) recorder.emplace(*estimator);
  engine.setEstimator(recorder ? &*recorder : estimator);
  if (inputs != nullptr) inputs->clear();
  std::vector<EstimateRow> out;
  const auto emitted = [&](std::int64_t time_us) {
    out.push_back(rowOf(engine.outbox().frames, engine.codec(), time_us));
    if (inputs != nullptr) inputs->push_back(recorder ? recorder->take() : CycleInputRow{});
  };
  std::int64_t now_ns = 0;
  for (const drv::CandumpRecord& r : records) {
    if (r.frame.time_us < 0 || r.frame.time_us > kMaxReplayTimeUs) {
      throw std::runtime_error(fmt::format(
          "a frame at log time {:.6g} s: beyond the offline replay's clock (64-bit nanoseconds, at most "
          "{:.6g} s); "
          "move the log with 'gripforce retime --start-s'",
          static_cast<double>(r.frame.time_us) * 1e-6, static_cast<double>(kMaxReplayTimeUs) * 1e-6));
    }
    now_ns = r.frame.time_us * 1000;
    if (engine.onFrame(r.frame, now_ns) != daemon::rt::CycleEvent::kNone) emitted(r.frame.time_us);
    // More cycles done at once (one overtaking others): the daemon's loop emits them before it sleeps.
    while (engine.nextDeadlineNs() <= now_ns && engine.onTick(now_ns) != daemon::rt::CycleEvent::kNone)
      emitted(r.frame.time_us);
  }
  // The log ends: cycles still pending go stale at their deadlines.
  for (std::int64_t t = engine.nextDeadlineNs(); t != daemon::rt::kNoDeadline; t = engine.nextDeadlineNs()) {
    now_ns = std::max(now_ns, t);
    if (engine.onTick(now_ns) != daemon::rt::CycleEvent::kNone) emitted(now_ns / 1000);
  }
  return out;
}

std::vector<EstimateRow> readCapturedForces(const std::vector<drv::CandumpRecord>& records,
                                            const drv::ProtocolConfig& protocol, std::uint64_t& unpaired) {
  const drv::Codec codec(protocol);
  std::vector<EstimateRow> out;
  unpaired = 0;
  // A pair is the left and the right frame of one sequence; the daemon sends left then right.
  bool have_left = false;
  EstimateRow pending;
  for (const drv::CandumpRecord& r : records) {
    drv::Jaw jaw{};
    drv::ForceEstimate fe;
    if (codec.decodeForce(r.frame, jaw, fe) != drv::DecodeStatus::kOk) continue;
    const std::size_t j = static_cast<std::size_t>(jaw);
    if (jaw == drv::Jaw::kLeft) {
      if (have_left) ++unpaired;
      pending = EstimateRow{};
      pending.sequence = fe.sequence;
      pending.time_us = r.frame.time_us;
      pending.jaw[j] = fe;
      pending.frames[j] = r.frame;
      have_left = true;
    } else if (have_left && fe.sequence == pending.sequence) {
      pending.jaw[j] = fe;
      pending.frames[j] = r.frame;
      out.push_back(pending);
      have_left = false;
    } else {
      ++unpaired;
    }
  }
  if (have_left) ++unpaired;
  return out;
}

std::vector<TruthRow> readTruthCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open truth CSV");
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(path + ":1: empty file, expected a header");
  std::vector<std::string> names;
  {
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) names.push_back(cell);
  }
  auto column = [&](const char* name) {
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end()) throw std::runtime_error(path + ":1: no column '" + name + "'");
    return static_cast<std::size_t>(it - names.begin());
  };
  const std::size_t c_seq = column("seq");
  const std::size_t c_left = column("force_true_l_n");
  const std::size_t c_right = column("force_true_r_n");
  std::vector<TruthRow> rows;
  std::size_t line_no = 1;
  std::vector<std::string> cells;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    cells.clear();
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (cells.size() != names.size()) {
      throw std::runtime_error(
          fmt::format("{}:{}: {} columns, header has {}", path, line_no, cells.size(), names.size()));
    }
    TruthRow row;
    try {
      const long seq = std::stol(cells[c_seq]);
      if (seq < 0 || seq > 255) throw std::out_of_range("seq");
      row.sequence = static_cast<std::uint8_t>(seq);
      row.force_n[0] = std::stod(cells[c_left]);
      row.force_n[1] = std::stod(cells[c_right]);
    } catch (const std::exception&) {
      throw std::runtime_error(fmt::format("{}:{}: malformed number", path, line_no));
    }
    rows.push_back(row);
  }
  setTruthNoise(rows);
  return rows;
}

double whiteNoiseSd(std::span<const double> y) {
  std::vector<double> d2;  // squared second differences
  d2.reserve(y.size());
  for (std::size_t t = 1; t + 1 < y.size(); ++t) {
    const double d = y[t + 1] - 2.0 * y[t] + y[t - 1];
    if (std::isfinite(d)) d2.push_back(d * d);
  }
  if (d2.size() < 10) return 0.0;
  const std::size_t keep = d2.size() - d2.size() / 100;  // drop the largest 1 %
  std::nth_element(d2.begin(), d2.begin() + static_cast<std::ptrdiff_t>(keep - 1), d2.end());
  double sum = 0.0;
  for (std::size_t i = 0; i < keep; ++i) sum += d2[i];
  // var(d) = 6σ² for white noise; the kept 99 % of a Gaussian hold 0.9248 of its variance each.
  constexpr double kKeptVarianceShare = 0.9248;
  return std::sqrt(sum / static_cast<double>(keep) / kKeptVarianceShare / 6.0);
}

void setTruthNoise(std::vector<TruthRow>& truth) {
  std::vector<double> y(truth.size());
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    for (std::size_t k = 0; k < truth.size(); ++k) y[k] = truth[k].force_n[j];
    const double sd = whiteNoiseSd(y);
    for (TruthRow& r : truth) r.noise_sd_n[j] = sd;
  }
}

std::vector<TruthRow> truthFromSensorFrames(const std::vector<drv::CandumpRecord>& records,
                                            const drv::ProtocolConfig& protocol) {
  const drv::Codec codec(protocol);
  std::vector<TruthRow> rows;
  for (const drv::CandumpRecord& r : records) {
    drv::SensorForce s;
    if (codec.decodeSensor(r.frame, s) != drv::DecodeStatus::kOk) continue;
    rows.push_back(TruthRow{s.sequence, {s.force_n[0], s.force_n[1]}, {}});
  }
  setTruthNoise(rows);
  return rows;
}

std::vector<long> placeOutputs(const std::vector<EstimateRow>& outputs,
                               const std::vector<std::uint8_t>& reference_seq, double period_us) {
  std::vector<long> placed(outputs.size(), -1);
  std::size_t prev = 0;
  std::int64_t prev_time_us = 0;
  bool first = true;
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const std::size_t base = first ? 0 : prev + 1;
    if (base >= reference_seq.size()) continue;
    const EstimateRow& row = outputs[i];
    std::size_t m = base + static_cast<std::uint8_t>(row.sequence - reference_seq[base]);
    const double estimate =
        first ? static_cast<double>(base)
              : static_cast<double>(prev) +
                    std::max(1.0, std::round(static_cast<double>(row.time_us - prev_time_us) / period_us));
    while (m + 256 < reference_seq.size() &&
           std::abs(static_cast<double>(m + 256) - estimate) < std::abs(static_cast<double>(m) - estimate)) {
      m += 256;
    }
    if (m >= reference_seq.size() || reference_seq[m] != row.sequence) continue;
    placed[i] = static_cast<long>(m);
    first = false;
    prev = m;
    prev_time_us = row.time_us;
  }
  return placed;
}

std::vector<long> matchTruth(const std::vector<EstimateRow>& outputs, const std::vector<TruthRow>& truth,
                             double period_us) {
  std::vector<std::uint8_t> seqs;
  seqs.reserve(truth.size());
  for (const TruthRow& t : truth) seqs.push_back(t.sequence);
  return placeOutputs(outputs, seqs, period_us);
}

Evaluation evaluate(const std::vector<EstimateRow>& outputs, const std::vector<TruthRow>& truth,
                    double period_us) {
  return evaluatePlaced(outputs, matchTruth(outputs, truth, period_us), truth);
}

AbsStats absStats(std::vector<double>& v) {
  AbsStats a;
  a.count = v.size();
  if (v.empty()) return a;
  double sum = 0.0, sum2 = 0.0;
  for (double x : v) {
    sum += x;
    sum2 += x * x;
  }
  const double n = static_cast<double>(v.size());
  a.mean = sum / n;
  a.rms = std::sqrt(sum2 / n);
  a.sd = std::sqrt(std::max(0.0, sum2 / n - a.mean * a.mean));
  a.p99 = est::nearestRankQuantile(v, 0.99);  // sorts v
  a.max = v.back();
  return a;
}

Evaluation evaluatePlaced(const std::vector<EstimateRow>& outputs, const std::vector<long>& placed,
                          const std::vector<TruthRow>& truth) {
  Evaluation e;
  e.outputs = outputs.size();
  e.truth_rows = truth.size();
  std::array<std::vector<double>, drv::kJawCount> errors;
  std::array<std::uint64_t, drv::kJawCount> within{};
  std::array<std::uint64_t, drv::kJawCount> with_sigma{};
  std::array<double, drv::kJawCount> noise_sum{};
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const EstimateRow& row = outputs[i];
    if (i >= placed.size() || placed[i] < 0) {
      ++e.unmatched;
      continue;
    }
    const auto k = static_cast<std::size_t>(placed[i]);
    ++e.matched;
    for (std::size_t j = 0; j < drv::kJawCount; ++j) {
      const drv::ForceEstimate& fe = row.jaw[j];
      if ((fe.flags & drv::force_flags::kValid) == 0) {
        ++e.jaw[j].invalid;
        continue;
      }
      if (!std::isfinite(truth[k].force_n[j])) {
        ++e.jaw[j].no_truth;  // e.g. an imported recording's right jaw: no sensor
        continue;
      }
      const bool ood = (fe.flags & drv::force_flags::kOutOfDistribution) != 0;
      if (ood) ++e.jaw[j].out_of_distribution;
      const double err = std::abs(fe.force_n - truth[k].force_n[j]);
      errors[j].push_back(err);
      noise_sum[j] += truth[k].noise_sd_n[j];
      if (fe.sigma_n >= 0.0) {
        ++with_sigma[j];
        if (err <= 3.0 * scoringSigmaN(fe.sigma_n, truth[k].noise_sd_n[j])) {
          ++within[j];
          if (ood) ++e.jaw[j].within_3sigma_ood;
        } else {
          ++e.jaw[j].beyond_3sigma;
          if (ood) ++e.jaw[j].beyond_3sigma_ood;
        }
      }
    }
  }
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    JawErrorStats& s = e.jaw[j];
    std::vector<double>& v = errors[j];
    s.valid = v.size();
    if (v.empty()) continue;
    const AbsStats a = absStats(v);
    s.mean_n = a.mean;
    s.rmse_n = a.rms;
    s.sd_n = a.sd;
    s.p99_n = a.p99;
    s.max_n = a.max;
    s.within_3sigma =
        with_sigma[j] > 0 ? static_cast<double>(within[j]) / static_cast<double>(with_sigma[j]) : 0.0;
    s.with_sigma = with_sigma[j];
    s.truth_noise_sd_n = noise_sum[j] / static_cast<double>(v.size());
  }
  return e;
}

namespace {

// Consecutive captured rows this many cycles apart or more, by sequence number or by capture time, start a
// new segment: below half the 256-cycle wrap, the sequence step is the number of cycles between them.
constexpr std::uint8_t kSegmentBreakCycles = 128;

struct SegmentScore {
  bool fits = false;           ///< every row found a reference row
  std::uint64_t compared = 0;  ///< valid captured jaw outputs
  std::uint64_t agreeing = 0;  ///< of which within kAlignToleranceN of a valid reference output
  long last = -1;              ///< reference index of the last row
  [[nodiscard]] double share() const {
    return compared > 0 ? static_cast<double>(agreeing) / static_cast<double>(compared) : 0.0;
  }
};

// Places captured rows [begin, end) from reference row `anchor` (the first row's) on: each next row at the
// first reference row after the previous one with its sequence number. `out`, if given, gets the indices.
SegmentScore walkSegment(const std::vector<EstimateRow>& captured, const std::vector<EstimateRow>& reference,
                         std::size_t begin, std::size_t end, std::size_t anchor, std::vector<long>* out) {
  SegmentScore s;
  std::size_t m = anchor;
  for (std::size_t i = begin; i < end; ++i) {
    if (i > begin) {
      const std::size_t limit = std::min(reference.size(), m + 1 + 256);
      std::size_t k = m + 1;
      while (k < limit && reference[k].sequence != captured[i].sequence) ++k;
      if (k >= limit) return s;
      m = k;
    }
    if (out != nullptr) (*out)[i] = static_cast<long>(m);
    for (std::size_t j = 0; j < drv::kJawCount; ++j) {
      const drv::ForceEstimate& c = captured[i].jaw[j];
      const drv::ForceEstimate& r = reference[m].jaw[j];
      if ((c.flags & drv::force_flags::kValid) == 0) continue;
      ++s.compared;
      if ((r.flags & drv::force_flags::kValid) != 0 && std::abs(c.force_n - r.force_n) <= kAlignToleranceN)
        ++s.agreeing;
    }
  }
  s.fits = true;
  s.last = static_cast<long>(m);
  return s;
}

double medianCyclePeriodUs(const std::vector<EstimateRow>& captured) {
  std::vector<std::int64_t> steps;
  for (std::size_t i = 1; i < captured.size(); ++i) {
    const std::int64_t dt = captured[i].time_us - captured[i - 1].time_us;
    if (static_cast<std::uint8_t>(captured[i].sequence - captured[i - 1].sequence) == 1 && dt >= 0)
      steps.push_back(dt);
  }
  if (steps.empty()) return 0.0;
  std::nth_element(steps.begin(), steps.begin() + static_cast<long>(steps.size() / 2), steps.end());
  return static_cast<double>(steps[steps.size() / 2]);
}

}  // namespace

CaptureAlignment alignCapture(const std::vector<EstimateRow>& captured,
                              const std::vector<EstimateRow>& reference) {
  CaptureAlignment a;
  a.reference_index.assign(captured.size(), -1);
  a.capture_period_us = medianCyclePeriodUs(captured);
  const auto seconds = [&](std::size_t i) {
    return static_cast<double>(captured[i].time_us - captured.front().time_us) * 1e-6;
  };
  std::size_t lower = 0;  // segments are placed in order: the next one after the previous one's last row
  for (std::size_t begin = 0; begin < captured.size();) {
    std::size_t end = begin + 1;
    for (; end < captured.size(); ++end) {
      const auto step = static_cast<std::uint8_t>(captured[end].sequence - captured[end - 1].sequence);
      const std::int64_t dt_us = captured[end].time_us - captured[end - 1].time_us;
      const bool far_in_time =
          dt_us < 0 || (a.capture_period_us > 0.0 &&
                        static_cast<double>(dt_us) >= kSegmentBreakCycles * a.capture_period_us);
      if (step == 0 || step >= kSegmentBreakCycles || far_in_time) break;
    }
    ++a.segments;
    const std::size_t window_end = std::min(end, begin + kAlignScoreRows);
    SegmentScore best, second;
    std::size_t best_anchor = 0, second_anchor = 0;
    for (std::size_t k = lower; k < reference.size(); ++k) {
      if (reference[k].sequence != captured[begin].sequence) continue;
      const SegmentScore s = walkSegment(captured, reference, begin, window_end, k, nullptr);
      if (!s.fits) continue;
      if (!best.fits || s.agreeing > best.agreeing) {
        second = best;
        second_anchor = best_anchor;
        best = s;
        best_anchor = k;
      } else if (!second.fits || s.agreeing > second.agreeing) {
        second = s;
        second_anchor = k;
      }
    }
    const std::string where = fmt::format("capture rows {}..{} ({:.3f} s to {:.3f} s after its first)", begin,
                                          end - 1, seconds(begin), seconds(end - 1));
    if (!best.fits) {
      a.error = fmt::format(
          "{}: no place among the {} cycles of the offline replay (after cycle {}) fits their sequence "
          "numbers: "
          "a capture of another, or a longer, log",
          where, reference.size(), lower);
      std::fill(a.reference_index.begin(), a.reference_index.end(), -1);  // all or nothing
      return a;
    }
    if (best.compared < kAlignMinCompared) {  // too short to tell its place: left unmatched
      begin = end;
      continue;
    }
    if (best.share() < kAlignMinAgreement) {
      a.error = fmt::format(
          "{}: their forces do not match the offline replay of the log: at best {:.1f} % of {} valid jaw "
          "outputs agree within {} N (at cycle {}), need {:.0f} %: a capture of another log, or gripforced "
          "ran "
          "another model or configuration",
          where, 100.0 * best.share(), best.compared, kAlignToleranceN, best_anchor,
          100.0 * kAlignMinAgreement);
      std::fill(a.reference_index.begin(), a.reference_index.end(), -1);  // all or nothing
      return a;
    }
    if (second.fits && second.share() > best.share() - kAlignMinSeparation) {
      a.error = fmt::format(
          "{}: ambiguous: placed at cycle {} of the log, {:.1f} % of {} valid jaw outputs agree; at cycle "
          "{}, "
          "{:.1f} %",
          where, best_anchor, 100.0 * best.share(), best.compared, second_anchor, 100.0 * second.share());
      std::fill(a.reference_index.begin(), a.reference_index.end(), -1);  // all or nothing
      return a;
    }
    if (second.fits) a.runner_up = std::max(a.runner_up, second.share());
    const SegmentScore full = walkSegment(captured, reference, begin, end, best_anchor, &a.reference_index);
    if (a.first_index < 0) a.first_index = static_cast<long>(best_anchor);
    a.compared += full.compared;
    a.agreeing += full.agreeing;
    ++a.placed_segments;
    lower = static_cast<std::size_t>(full.last) + 1;
    begin = end;
  }
  if (a.placed_segments == 0) {
    a.error = fmt::format(
        "no run of the capture has {} valid jaw outputs to compare with the offline replay (of {} rows in {} "
        "runs): nothing to align",
        kAlignMinCompared, captured.size(), a.segments);
  } else if (static_cast<double>(a.agreeing) < kAlignMinAgreement * static_cast<double>(a.compared)) {
    a.error = fmt::format(
        "only {:.1f} % of the capture's {} valid jaw outputs agree with the offline replay where placed, "
        "need "
        "{:.0f} %: gripforced ran another model or configuration",
        100.0 * static_cast<double>(a.agreeing) / static_cast<double>(a.compared), a.compared,
        100.0 * kAlignMinAgreement);
  }
  if (!a.error.empty()) std::fill(a.reference_index.begin(), a.reference_index.end(), -1);
  return a;
}

std::string formatEvaluation(const Evaluation& e) {
  std::string s = fmt::format("outputs {} matched {} unmatched {} (truth rows {})\n", e.outputs, e.matched,
                              e.unmatched, e.truth_rows);
  s += "jaw    valid  invalid    ood   mean_N     SD_N    p99_N    max_N   rmse_N  in_3sigma  ood_catch  "
       "ood_false\n";
  // Table II columns: statistics of |estimate - truth| over the valid outputs.
  const char* names[] = {"left ", "right"};
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    const JawErrorStats& x = e.jaw[j];
    s += fmt::format(
        "{} {:7d} {:8d} {:6d} {:8.3f} {:8.3f} {:8.3f} {:8.3f} {:8.3f} {:9.1f}% {:9.1f}% {:9.2f}%\n", names[j],
        x.valid, x.invalid, x.out_of_distribution, x.mean_n, x.sd_n, x.p99_n, x.max_n, x.rmse_n,
        100.0 * x.within_3sigma, 100.0 * x.oodCatchRate(), 100.0 * x.oodFalseFlagRate());
  }
  return s;
}

void writeEstimateCsv(const std::string& path, const std::vector<EstimateRow>& outputs,
                      const std::vector<TruthRow>& truth, double period_us) {
  writeEstimateCsv(path, outputs, matchTruth(outputs, truth, period_us), truth);
}

void writeEstimateCsv(const std::string& path, const std::vector<EstimateRow>& outputs,
                      const std::vector<long>& placed, const std::vector<TruthRow>& truth) {
  drv::OutputFile f;  // an old file stays as it was unless the whole CSV is written
  if (!f.open(path)) throw std::runtime_error(f.error());
  bool ok = f.write(
      "time_us,seq,force_l_n,sigma_l_n,flags_l,force_r_n,sigma_r_n,flags_r,truth_l_n,"
      "truth_r_n\n");
  for (std::size_t i = 0; i < outputs.size() && ok; ++i) {
    const EstimateRow& row = outputs[i];
    std::array<std::string, drv::kJawCount> truth_cell;
    for (std::size_t j = 0; j < drv::kJawCount; ++j) {
      const bool none = i >= placed.size() || placed[i] < 0;
      const double t = none ? std::nan("") : truth[static_cast<std::size_t>(placed[i])].force_n[j];
      if (std::isfinite(t)) truth_cell[j] = fmt::format("{:.9g}", t);
    }
    ok = f.print("%lld,%u,%.3f,%.3f,%u,%.3f,%.3f,%u,%s,%s\n", static_cast<long long>(row.time_us),
                 row.sequence, row.jaw[0].force_n, row.jaw[0].sigma_n, row.jaw[0].flags, row.jaw[1].force_n,
                 row.jaw[1].sigma_n, row.jaw[1].flags, truth_cell[0].c_str(), truth_cell[1].c_str());
  }
  if (!ok || !f.commit()) throw std::runtime_error(f.error());
}

}  // namespace gripforce::cli
