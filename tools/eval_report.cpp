// SPDX-License-Identifier: MIT
#include "tools/eval_report.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <stdexcept>

#include <sys/wait.h>

#include "drivers/output_file.hpp"

namespace gripforce::cli {
namespace {

constexpr std::array<const char*, drv::kJawCount> kJawSuffix{"l", "r"};
constexpr std::array<const char*, drv::kJawCount> kJawName{"left", "right"};

bool valid(const drv::ForceEstimate& f) { return (f.flags & est::est_flags::kValid) != 0; }

// A JSON number, or null for a value that is not finite.
std::string num(double v) { return std::isfinite(v) ? fmt::format("{:.6g}", v) : "null"; }

std::string jsonString(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += fmt::format("\\u{:04x}", static_cast<unsigned>(c));
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string statsJson(const AbsStats& a) {
  if (a.count == 0)
    return "{\"count\": 0, \"mean_n\": null, \"sd_n\": null, \"p99_n\": null, \"max_n\": null}";
  return fmt::format("{{\"count\": {}, \"mean_n\": {}, \"sd_n\": {}, \"p99_n\": {}, \"max_n\": {}}}", a.count,
                     num(a.mean), num(a.sd), num(a.p99), num(a.max));
}

// A table cell of a statistic in N, or "–" when nothing was measured.
std::string cell(double v, std::uint64_t count) { return count > 0 ? fmt::format("{:.3f}", v) : "–"; }

std::string share(std::uint64_t part, std::uint64_t whole) {
  return whole > 0 ? fmt::format("{:.1f} %", 100.0 * static_cast<double>(part) / static_cast<double>(whole))
                   : "–";
}

void writeOrThrow(drv::OutputFile& f, bool ok) {
  if (!ok) throw std::runtime_error(f.error());
}

std::string shellQuote(const std::string& s) {
  std::string out = "'";
  for (const char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

// gnuplot's string literal (single quotes: no escapes but '' for ').
std::string gpString(const std::string& s) {
  std::string out = "'";
  for (const char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

void writePredictions(const std::string& path, const ReportCycles& c,
                      const std::vector<ReportSeries>& series) {
  drv::OutputFile f;
  if (!f.open(path)) throw std::runtime_error(f.error());
  std::string header = "cycle,log,time_s,seq";
  for (std::size_t m = 0; m < est::kMotors; ++m) header += fmt::format(",q_m{}_rad", m);
  for (std::size_t m = 0; m < est::kMotors; ++m) header += fmt::format(",tau_m{}_nm", m);
  header += ",truth_l_n,truth_r_n,sensor_l_n,sensor_r_n";
  for (const ReportSeries& s : series) {
    for (std::size_t j = 0; j < drv::kJawCount; ++j) {
      header += fmt::format(",{0}_force_{1}_n,{0}_sigma_{1}_n", s.label, kJawSuffix[j]);
      for (const est::est_flags::FlagName& flag : est::est_flags::kNames)
        header += fmt::format(",{}_{}_{}", s.label, flag.name, kJawSuffix[j]);
    }
  }
  writeOrThrow(f, f.write(header + "\n"));
  const auto optional = [](double v, const char* format) {
    return std::isfinite(v) ? fmt::format(fmt::runtime(format), v) : std::string();
  };
  std::string line;
  std::size_t log = 0;
  for (std::size_t k = 0; k < c.time_us.size(); ++k) {
    while (log + 1 < c.log_begin.size() && k >= c.log_begin[log + 1]) ++log;
    line = fmt::format("{},{},{:.6f},{}", k, log, static_cast<double>(c.time_us[k] - c.start_us) * 1e-6,
                       c.sequence[k]);
    const CycleInputRow& in = c.inputs[k];
    for (std::size_t m = 0; m < est::kMotors; ++m)
      line += in.estimated ? fmt::format(",{:.9g}", in.input.position_rad[m]) : std::string(",");
    for (std::size_t m = 0; m < est::kMotors; ++m)
      line += in.estimated ? fmt::format(",{:.9g}", in.input.torque_nm[m]) : std::string(",");
    for (std::size_t j = 0; j < drv::kJawCount; ++j) line += "," + optional(c.truth_n[k][j], "{:.6f}");
    for (std::size_t j = 0; j < drv::kJawCount; ++j) line += "," + optional(c.sensor_n[k][j], "{:.6f}");
    for (const ReportSeries& s : series) {
      for (std::size_t j = 0; j < drv::kJawCount; ++j) {
        if (!s.present[k]) {
          line += std::string(2 + est::est_flags::kNames.size(), ',');
          continue;
        }
        const drv::ForceEstimate& fe = s.rows[k].jaw[j];
        line += fmt::format(",{:.3f},", fe.force_n);
        if (fe.sigma_n >= 0.0) line += fmt::format("{:.3f}", fe.sigma_n);
        for (const est::est_flags::FlagName& flag : est::est_flags::kNames)
          line += (fe.flags & flag.bit) != 0 ? ",1" : ",0";
      }
    }
    line += '\n';
    writeOrThrow(f, f.write(line));
  }
  writeOrThrow(f, f.commit());
}

void writeChi2Hist(const std::string& path, const std::vector<ReportSeries>& series, const Report& r) {
  drv::OutputFile f;
  if (!f.open(path)) throw std::runtime_error(f.error());
  std::string header = "bin_lo,bin_hi,chi2_1_share";
  for (const ReportSeries& s : series)
    for (std::size_t j = 0; j < drv::kJawCount; ++j)
      header += fmt::format(",{}_{}_share", s.label, kJawSuffix[j]);
  writeOrThrow(f, f.write(header + "\n"));
  for (std::size_t b = 0; b <= kChi2Bins; ++b) {
    const double lo = static_cast<double>(b) * kChi2BinWidth;
    const double hi = b < kChi2Bins ? lo + kChi2BinWidth : std::numeric_limits<double>::infinity();
    std::string line = fmt::format("{:.3f},{},{:.6g}", lo, b < kChi2Bins ? fmt::format("{:.3f}", hi) : "inf",
                                   chi2OneProbability(lo, hi));
    for (std::size_t s = 0; s < series.size(); ++s)
      for (std::size_t j = 0; j < drv::kJawCount; ++j)
        line += r.series[s][j].chi2_count > 0 ? fmt::format(",{:.6g}", r.series[s][j].chi2_hist[b]) : ",";
    writeOrThrow(f, f.write(line + "\n"));
  }
  writeOrThrow(f, f.commit());
}

// What the figures show: a window at full rate and the whole run decimated.
struct FigureView {
  double w0_s = 0.0, w1_s = 0.0;                 ///< the window [s from the start]
  std::size_t every = 1;                         ///< whole run and error plot: one cycle in this many
  std::array<bool, drv::kJawCount> has_truth{};  ///< a jaw without any truth (a bench with one sensor)
};

FigureView figureView(const ReportCycles& c) {
  FigureView v;
  const std::size_t n = c.time_us.size();
  const double end_s = n > 0 ? static_cast<double>(c.time_us.back() - c.start_us) * 1e-6 : 0.0;
  // The window: 5 s from 1 s before the first grip (|truth| > 0.5 N on either jaw), inside the run.
  constexpr double kWindowS = 5.0;
  double first_grip_s = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    if (std::abs(c.truth_n[k][0]) > 0.5 || std::abs(c.truth_n[k][1]) > 0.5) {
      first_grip_s = static_cast<double>(c.time_us[k] - c.start_us) * 1e-6;
      break;
    }
  }
  v.w0_s = std::max(0.0, std::min(first_grip_s - 1.0, end_s - kWindowS));
  v.w1_s = std::min(end_s, v.w0_s + kWindowS);
  v.every = std::max<std::size_t>(1, n / 4000);  // ≤ ~4000 points per curve
  for (std::size_t j = 0; j < drv::kJawCount; ++j)
    for (std::size_t k = 0; k < n && !v.has_truth[j]; ++k) v.has_truth[j] = std::isfinite(c.truth_n[k][j]);
  return v;
}

// The figures' data: figures/window.csv (the window's cycles) and figures/whole.csv (one cycle in `every`),
// with predictions.csv's column names for what gnuplot draws. gnuplot reads a file once per curve: from
// these small files rather than predictions.csv, a long pooled run draws in seconds.
void writeFigureData(const std::string& dir, const ReportCycles& c, const std::vector<ReportSeries>& series,
                     const FigureView& v) {
  std::string header = "time_s,truth_l_n,truth_r_n";
  for (const ReportSeries& s : series)
    for (std::size_t j = 0; j < drv::kJawCount; ++j)
      header += fmt::format(",{0}_force_{1}_n,{0}_sigma_{1}_n,{0}_valid_{1}", s.label, kJawSuffix[j]);
  for (const bool whole : {false, true}) {
    drv::OutputFile f;
    if (!f.open(dir + (whole ? "/figures/whole.csv" : "/figures/window.csv")))
      throw std::runtime_error(f.error());
    writeOrThrow(f, f.write(header + "\n"));
    std::string line;
    for (std::size_t k = 0; k < c.time_us.size(); ++k) {
      const double t_s = static_cast<double>(c.time_us[k] - c.start_us) * 1e-6;
      if (whole ? k % v.every != 0 : (t_s < v.w0_s || t_s > v.w1_s)) continue;
      line = fmt::format("{:.6f}", t_s);
      for (std::size_t j = 0; j < drv::kJawCount; ++j)
        line += std::isfinite(c.truth_n[k][j]) ? fmt::format(",{:.6f}", c.truth_n[k][j]) : std::string(",");
      for (const ReportSeries& s : series) {
        for (std::size_t j = 0; j < drv::kJawCount; ++j) {
          if (!s.present[k]) {
            line += ",,,";
            continue;
          }
          // Only valid outputs are drawn: a value not to be used is a gap, not a curve.
          const drv::ForceEstimate& fe = s.rows[k].jaw[j];
          if (!valid(fe)) {
            line += ",,,0";
            continue;
          }
          line += fmt::format(",{:.3f},{},1", fe.force_n,
                              fe.sigma_n >= 0.0 ? fmt::format("{:.3f}", fe.sigma_n) : "");
        }
      }
      writeOrThrow(f, f.write(line + "\n"));
    }
    writeOrThrow(f, f.commit());
  }
}

// The gnuplot script of the figures; run in `dir`.
std::string figureScript(const std::vector<ReportSeries>& series, const Report& r, const FigureView& v) {
  const double w0 = v.w0_s, w1 = v.w1_s;
  const std::size_t every = v.every;
  const auto& has_truth = v.has_truth;
  // Per series and jaw: any valid output (a bench's absent jaw has none). gnuplot aborts the script on a plot
  // with no point at all, so such a panel is drawn empty, saying why.
  std::vector<std::array<bool, drv::kJawCount>> any_valid(series.size());
  for (std::size_t s = 0; s < series.size(); ++s)
    for (std::size_t j = 0; j < drv::kJawCount; ++j)
      for (std::size_t k = 0; k < series[s].rows.size() && !any_valid[s][j]; ++k)
        any_valid[s][j] = series[s].present[k] && valid(series[s].rows[k].jaw[j]);
  const auto emptyPanel = [](const char* why) {
    return fmt::format(
        "set label 1 '{}' at graph 0.5, graph 0.5 center\nunset key\nplot [0:1][0:1] NaN notitle\n"
        "unset label 1\nset key top left opaque box\n",
        why);
  };
  std::string g;
  g += "set datafile separator ','\nset datafile missing ''\n";
  g += "set terminal pngcairo size 1600,1000 font 'DejaVu Sans,12' noenhanced\n";
  g += "set grid\nset key top left opaque box\n";
  for (std::size_t s = 0; s < series.size(); ++s) {
    const std::string& L = series[s].label;
    g += fmt::format("set output 'figures/force_{}.png'\n", L);
    g += fmt::format("set multiplot layout 2,2 title {}\n",
                     gpString(fmt::format("{}: estimate with its ±3σ band and the truth", L)));
    for (std::size_t j = 0; j < drv::kJawCount; ++j) {
      for (int whole = 0; whole < 2; ++whole) {
        const std::string f = fmt::format("{}_force_{}_n", L, kJawSuffix[j]);
        const std::string sg = fmt::format("{}_sigma_{}_n", L, kJawSuffix[j]);
        const std::string t = fmt::format("truth_{}_n", kJawSuffix[j]);
        const std::string file = whole ? "'figures/whole.csv'" : "'figures/window.csv'";
        g += fmt::format(
            "set title {}\n",
            gpString(fmt::format("{} jaw, {}", kJawName[j],
                                 whole ? (every > 1 ? fmt::format("whole run (one cycle in {})", every)
                                                    : std::string("whole run"))
                                       : fmt::format("{:.1f} s to {:.1f} s", w0, w1))));
        g += "set xlabel 'time from the start [s]'\nset ylabel 'grip force [N]'\n";
        g += has_truth[j] ? "unset label 1\n"
                          : "set label 1 'no truth on this jaw' at graph 0.5, graph 0.9 center front\n";
        if (!has_truth[j] && !any_valid[s][j]) {
          g += emptyPanel("no valid estimate and no truth on this jaw");
          continue;
        }
        g += whole ? "set xrange [*:*]\n" : fmt::format("set xrange [{}:{}]\n", w0, w1);
        g += fmt::format(
            "plot {0} using 'time_s':(column('{1}')-3*column('{2}')):(column('{1}')+3*"
            "column('{2}')) with filledcurves lc rgb '#b0c4de' title '±3σ', \\\n"
            "  '' using 'time_s':'{3}' with lines lw 2 lc rgb '#d62728' title 'truth', \\\n"
            "  '' using 'time_s':'{1}' with lines lw 1.5 lc rgb '#1f3b99' title 'estimate {4}'\n",
            file, f, sg, t, L);
      }
    }
    g += "unset multiplot\nunset label 1\n";
  }
  // Error against the measured force (seed Fig. 7), every series, per jaw.
  g += "set terminal pngcairo size 1600,700 font 'DejaVu Sans,12' noenhanced\n";
  g += "set output 'figures/error_vs_force.png'\nset xrange [*:*]\nset yrange [*:*]\n";
  g += "set multiplot layout 1,2 title 'estimation error against the true force'\n";
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    g += fmt::format("set title '{} jaw'\nset xlabel 'true grip force [N]'\n", kJawName[j]);
    g += "set ylabel 'estimate - truth [N]'\n";
    bool drawn = false;
    for (std::size_t s = 0; s < series.size(); ++s) drawn = drawn || any_valid[s][j];
    if (!has_truth[j] || !drawn) {
      g += emptyPanel(!has_truth[j] ? "no truth on this jaw" : "no valid estimate on this jaw");
      continue;
    }
    std::string plot = "plot ";
    for (std::size_t s = 0; s < series.size(); ++s) {
      plot += fmt::format(
          "{}'figures/whole.csv' using 'truth_{}_n':(column('{}_valid_{}') > 0 ? "
          "column('{}_force_{}_n')-"
          "column('truth_{}_n') : NaN) with points pt 7 ps 0.4 lc {} title '{}'",
          s > 0 ? ", \\\n  " : "", kJawSuffix[j], series[s].label, kJawSuffix[j], series[s].label,
          kJawSuffix[j], kJawSuffix[j], s + 1, series[s].label);
    }
    g += plot + "\n";
  }
  g += "unset multiplot\n";
  // The e²/σ² histogram against χ²(1) (seed Fig. 10/11), per jaw.
  g += "set output 'figures/chi2.png'\nset logscale y\nset xrange [0:6]\nset yrange [1e-3:20]\n";
  g += "set key top right\n";
  g += fmt::format(
      "set multiplot layout 1,2 title {}\n",
      gpString(fmt::format("histogram of e²/σ² (bins of {}) against the χ²(1) density", kChi2BinWidth)));
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    g += fmt::format("set title '{} jaw'\nset xlabel 'e²/σ²'\nset ylabel 'density'\n", kJawName[j]);
    std::string plot =
        "plot x > 0 ? exp(-x/2)/sqrt(2*pi*x) : NaN with lines lw 3 lc rgb 'black' title 'χ²(1)'";
    for (std::size_t s = 0; s < series.size(); ++s) {
      if (r.series[s][j].chi2_count == 0) continue;  // no σ (or no truth): nothing to draw
      plot += fmt::format(
          ", \\\n  'chi2_hist.csv' every ::0::{} using (column('bin_lo')+{}/2):(column('{}_{}_share')/{}) "
          "with histeps lw 2 lc {} title '{}'",
          kChi2Bins - 1, kChi2BinWidth, series[s].label, kJawSuffix[j], kChi2BinWidth, s + 1,
          series[s].label);
    }
    g += plot + "\n";
  }
  g += "unset multiplot\n";
  return g;
}

}  // namespace

std::vector<bool> zeroForceCycles(const std::vector<double>& truth_n, std::size_t min_cycles,
                                  double threshold_n) {
  std::vector<bool> zero(truth_n.size(), false);
  std::size_t begin = 0;
  for (std::size_t k = 0; k <= truth_n.size(); ++k) {
    const bool in = k < truth_n.size() && std::isfinite(truth_n[k]) && std::abs(truth_n[k]) <= threshold_n;
    if (in) continue;
    if (k - begin >= std::max<std::size_t>(min_cycles, 1))
      std::fill(zero.begin() + static_cast<long>(begin), zero.begin() + static_cast<long>(k), true);
    begin = k + 1;
  }
  return zero;
}

double chi2OneProbability(double lo, double hi) {
  // χ²(1) is the square of a standard normal: P(X ≤ x) = erf(sqrt(x / 2)).
  const auto cdf = [](double x) { return std::isinf(x) ? 1.0 : std::erf(std::sqrt(std::max(0.0, x) / 2.0)); };
  return cdf(hi) - cdf(lo);
}

namespace {
/// Cycle k's truth noise (none recorded: a noise-free truth).
std::array<double, drv::kJawCount> truthNoise(const ReportCycles& c, std::size_t k) {
  return k < c.truth_noise_sd_n.size() ? c.truth_noise_sd_n[k] : std::array<double, drv::kJawCount>{};
}
}  // namespace

Report buildReport(const ReportCycles& c, const std::vector<ReportSeries>& series) {
  Report r;
  const std::size_t n = c.time_us.size();
  const auto min_cycles = static_cast<std::size_t>(std::lround(kZeroForceMinS / c.period_s));
  std::vector<TruthRow> truth(n);
  for (std::size_t k = 0; k < n; ++k) truth[k] = TruthRow{c.sequence[k], c.truth_n[k], truthNoise(c, k)};
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    // Per log: a zero-force run does not continue from one pooled log into the next.
    r.zero[j].clear();
    for (std::size_t i = 0; i < std::max<std::size_t>(1, c.log_begin.size()); ++i) {
      const std::size_t begin = i < c.log_begin.size() ? c.log_begin[i] : 0;
      const std::size_t end = i + 1 < c.log_begin.size() ? c.log_begin[i + 1] : n;
      std::vector<double> t;
      for (std::size_t k = begin; k < end; ++k) t.push_back(c.truth_n[k][j]);
      const std::vector<bool> z = zeroForceCycles(t, min_cycles, c.zero_force_n);
      r.zero[j].insert(r.zero[j].end(), z.begin(), z.end());
    }
    std::vector<double> sensor;
    for (std::size_t k = 0; k < n; ++k) {
      if (!r.zero[j][k]) continue;
      ++r.zero_cycles[j];
      if (std::isfinite(c.sensor_n[k][j])) sensor.push_back(std::abs(c.sensor_n[k][j]));
    }
    r.zero_sensor[j] = absStats(sensor);
  }
  for (const ReportSeries& s : series) {
    std::array<JawReport, drv::kJawCount> jr{};
    // Table II exactly as the single-estimator table scores it: the outputs placed on their cycles.
    std::vector<EstimateRow> outputs;
    std::vector<long> placed;
    for (std::size_t k = 0; k < n; ++k) {
      if (!s.present[k]) continue;
      outputs.push_back(s.rows[k]);
      placed.push_back(std::isfinite(c.truth_n[k][0]) || std::isfinite(c.truth_n[k][1]) ? static_cast<long>(k)
                                                                                        : -1);
    }
    const Evaluation e = evaluatePlaced(outputs, placed, truth);
    for (std::size_t j = 0; j < drv::kJawCount; ++j) {
      JawReport& x = jr[j];
      x.error = e.jaw[j];
      std::vector<double> zero;
      std::array<std::uint64_t, kChi2Bins + 1> counts{};
      double chi2_sum = 0.0;
      for (std::size_t k = 0; k < n; ++k) {
        if (!s.present[k]) continue;
        const drv::ForceEstimate& fe = s.rows[k].jaw[j];
        ++x.outputs;
        if ((fe.flags & est::est_flags::kStale) != 0) ++x.stale;
        if ((fe.flags & est::est_flags::kOutOfDistribution) != 0) ++x.ood;
        if (!valid(fe)) continue;
        if (r.zero[j][k]) zero.push_back(std::abs(fe.force_n));
        const double t = c.truth_n[k][j];
        if (!std::isfinite(t) || !(fe.sigma_n > 0.0)) continue;
        const double sd = scoringSigmaN(fe.sigma_n, truthNoise(c, k)[j]);
        const double z2 = (fe.force_n - t) * (fe.force_n - t) / (sd * sd);
        chi2_sum += z2;
        ++x.chi2_count;
        ++counts[std::min(kChi2Bins, static_cast<std::size_t>(z2 / kChi2BinWidth))];
      }
      x.zero_estimate = absStats(zero);
      if (x.chi2_count > 0) {
        x.chi2_mean = chi2_sum / static_cast<double>(x.chi2_count);
        double tv = 0.0;
        for (std::size_t b = 0; b <= kChi2Bins; ++b) {
          const double lo = static_cast<double>(b) * kChi2BinWidth;
          const double hi = b < kChi2Bins ? lo + kChi2BinWidth : std::numeric_limits<double>::infinity();
          x.chi2_hist[b] = static_cast<double>(counts[b]) / static_cast<double>(x.chi2_count);
          tv += std::abs(x.chi2_hist[b] - chi2OneProbability(lo, hi));
        }
        x.chi2_distance = tv / 2.0;
      }
    }
    r.series.push_back(jr);
  }
  return r;
}

void writeReport(const std::string& dir, const ReportContext& ctx, const ReportCycles& c,
                 const std::vector<ReportSeries>& series, const Report& r, std::string& figures_error) {
  namespace fs = std::filesystem;
  const std::size_t n = c.time_us.size();
  const double duration_s = n > 0 ? static_cast<double>(c.time_us.back() - c.start_us) * 1e-6 : 0.0;
  writePredictions(dir + "/predictions.csv", c, series);
  writeChi2Hist(dir + "/chi2_hist.csv", series, r);

  // Figures: gnuplot on the CSVs just written (its script stays beside them, to redraw or restyle).
  figures_error.clear();
  std::error_code ec;
  fs::create_directories(dir + "/figures", ec);
  if (ec) throw std::runtime_error(dir + "/figures: " + ec.message());
  const FigureView view = figureView(c);
  writeFigureData(dir, c, series, view);
  {
    drv::OutputFile f;
    if (!f.open(dir + "/figures/figures.gp")) throw std::runtime_error(f.error());
    writeOrThrow(f, f.write("# gnuplot script of the figures: run in the report's directory, "
                            "gnuplot figures/figures.gp\n" +
                            figureScript(series, r, view)));
    writeOrThrow(f, f.commit());
  }
  const std::string run =
      "cd " + shellQuote(dir) + " && gnuplot figures/figures.gp >figures/gnuplot.log 2>&1";
  const int rc = ctx.figures ? std::system(run.c_str()) : 0;
  if (!ctx.figures) {
    figures_error = "not asked for (--no-figures)";
  } else if (rc != 0) {
    figures_error = WIFEXITED(rc) && WEXITSTATUS(rc) == 127
                        ? std::string("gnuplot not found (install gnuplot-nox: tools/install-deps --runtime)")
                        : "gnuplot failed (" + dir + "/figures/gnuplot.log)";
  }

  // summary.json
  std::string j = "{\n";
  j += fmt::format("  \"command\": {},\n", jsonString(ctx.command));
  j += "  \"logs\": [";
  for (std::size_t i = 0; i < ctx.logs.size(); ++i) {
    j += fmt::format("{}{{\"path\": {}, \"sha256\": {}, \"cycles\": {}}}", i > 0 ? ", " : "",
                     jsonString(ctx.logs[i].path), jsonString(ctx.logs[i].sha256), ctx.logs[i].cycles);
  }
  j += "],\n";
  j += fmt::format("  \"truth\": {},\n", jsonString(ctx.truth_source));
  j += ctx.capture_path.empty()
           ? std::string("  \"capture\": null,\n")
           : fmt::format("  \"capture\": {{\"path\": {}, \"sha256\": {}, \"alignment\": {}}},\n",
                         jsonString(ctx.capture_path), jsonString(ctx.capture_sha256),
                         jsonString(ctx.alignment));
  j += fmt::format("  \"cycles\": {},\n  \"duration_s\": {},\n  \"period_s\": {},\n", n, num(duration_s),
                   num(c.period_s));
  j += fmt::format(
      "  \"zero_force\": {{\"threshold_n\": {}, \"min_run_s\": {}, \"cycles\": {{\"left\": {}, \"right\": "
      "{}}}, "
      "\"sensor\": {{\"left\": {}, \"right\": {}}}}},\n",
      num(c.zero_force_n), num(kZeroForceMinS), r.zero_cycles[0], r.zero_cycles[1],
      statsJson(r.zero_sensor[0]), statsJson(r.zero_sensor[1]));
  j += fmt::format(
      "  \"chi2\": {{\"bin_width\": {}, \"hist_max\": {}, \"distance\": \"total variation distance between "
      "the "
      "e2/sigma2 histogram and chi2(1) on the bins (0 = identical, 1 = disjoint)\"}},\n",
      num(kChi2BinWidth), num(kChi2HistMax));
  j += "  \"flags\": [";
  for (std::size_t b = 0; b < est::est_flags::kNames.size(); ++b)
    j += fmt::format("{}{}", b > 0 ? ", " : "", jsonString(est::est_flags::kNames[b].name));
  j += "],\n  \"estimators\": [\n";
  for (std::size_t s = 0; s < series.size(); ++s) {
    const ReportSeries& S = series[s];
    j +=
        fmt::format("    {{\"label\": {}, \"kind\": {}, \"source\": {}, \"model\": {},\n     \"jaws\": {{",
                    jsonString(S.label), jsonString(est::toString(S.kind)), jsonString(S.source),
                    S.model_path.empty() ? std::string("null")
                                         : fmt::format("{{\"path\": {}, \"sha256\": {}}}",
                                                       jsonString(S.model_path), jsonString(S.model_sha256)));
    for (std::size_t jaw = 0; jaw < drv::kJawCount; ++jaw) {
      const JawReport& x = r.series[s][jaw];
      const JawErrorStats& e = x.error;
      const auto frac = [](std::uint64_t a, std::uint64_t b) {
        return b > 0 ? num(static_cast<double>(a) / static_cast<double>(b)) : std::string("null");
      };
      const bool scored = e.valid > 0;
      j += fmt::format(
          "{}\n      {}: {{\"outputs\": {}, \"valid\": {}, \"invalid\": {}, \"no_truth\": {}, "
          "\"stale_share\": {}, "
          "\"ood_share\": {},\n        \"error\": {{\"mean_n\": {}, \"sd_n\": {}, \"p99_n\": {}, \"max_n\": "
          "{}, "
          "\"rmse_n\": {}, \"within_3sigma\": {}, \"truth_noise_sd_n\": {}}},\n        \"ood_flag\": "
          "{{\"beyond_3sigma\": {}, \"catch_rate\": {}, \"false_flag_rate\": {}}},\n        \"zero_force\": "
          "{},\n        \"chi2\": {{\"count\": {}, \"mean\": {}, \"distance\": {}}}}}",
          jaw > 0 ? "," : "", jsonString(kJawName[jaw]), x.outputs, e.valid, e.invalid, e.no_truth,
          frac(x.stale, x.outputs), frac(x.ood, x.outputs), scored ? num(e.mean_n) : "null",
          scored ? num(e.sd_n) : "null", scored ? num(e.p99_n) : "null", scored ? num(e.max_n) : "null",
          scored ? num(e.rmse_n) : "null", x.chi2_count > 0 ? num(e.within_3sigma) : "null",
          scored ? num(e.truth_noise_sd_n) : "null", e.beyond_3sigma,
          e.beyond_3sigma > 0 ? num(e.oodCatchRate()) : "null",
          x.chi2_count > 0 ? num(e.oodFalseFlagRate()) : "null", statsJson(x.zero_estimate), x.chi2_count,
          x.chi2_count > 0 ? num(x.chi2_mean) : "null", x.chi2_count > 0 ? num(x.chi2_distance) : "null");
    }
    j += fmt::format("}}}}{}\n", s + 1 < series.size() ? "," : "");
  }
  j += "  ]\n}\n";
  {
    drv::OutputFile f;
    if (!f.open(dir + "/summary.json")) throw std::runtime_error(f.error());
    writeOrThrow(f, f.write(j));
    writeOrThrow(f, f.commit());
  }

  // report.md
  std::string m = "# gripforce evaluation report\n\n";
  m += fmt::format("Command: `{}`\n\n", ctx.command);
  if (ctx.logs.size() == 1) {
    m += fmt::format("- log: `{}` (SHA-256 `{}`): {} cycles, {:.3f} s at {:.0f} Hz\n", ctx.logs[0].path,
                     ctx.logs[0].sha256, n, duration_s, 1.0 / c.period_s);
  } else {
    m += fmt::format(
        "- {} logs pooled: {} cycles, {:.3f} s at {:.0f} Hz; every table is over all their cycles "
        "together (not an average of per-log figures); `log` in predictions.csv is the index below\n",
        ctx.logs.size(), n, duration_s, 1.0 / c.period_s);
    for (std::size_t i = 0; i < ctx.logs.size(); ++i) {
      m += fmt::format("  - {}: `{}` (SHA-256 `{}`): {} cycles\n", i, ctx.logs[i].path, ctx.logs[i].sha256,
                       ctx.logs[i].cycles);
    }
  }
  m += fmt::format("- truth: {}\n", ctx.truth_source);
  if (!ctx.capture_path.empty()) {
    m += fmt::format("- capture: `{}` (SHA-256 `{}`): {}\n", ctx.capture_path, ctx.capture_sha256,
                     ctx.alignment);
  }
  m += "\n| estimator | kind | source | model | model SHA-256 |\n|---|---|---|---|---|\n";
  for (const ReportSeries& S : series) {
    m += fmt::format("| {} | {} | {} | {} | {} |\n", S.label, est::toString(S.kind), S.source,
                     S.model_path.empty() ? "(none: physical model)" : "`" + S.model_path + "`",
                     S.model_path.empty() ? "" : "`" + S.model_sha256 + "`");
  }
  m += fmt::format(
      "\n## Table I: zero grip force\n\nOn the zero-force cycles: runs of at least {} s where |truth| ≤ {} N "
      "(left {} cycles, right {}). Statistics of |estimate| over the valid outputs there, and of the force "
      "sensor's own |reading| (the log's sensor frames) [N].\n\n",
      kZeroForceMinS, c.zero_force_n, r.zero_cycles[0], r.zero_cycles[1]);
  if (r.zero_cycles[0] + r.zero_cycles[1] == 0) {
    m += fmt::format(
        "No zero-force run: the truth never stays within {} N for {} s. With a measured truth (sensor "
        "noise), "
        "give a threshold above the sensor's noise (--zero-force-n).\n\n",
        c.zero_force_n, kZeroForceMinS);
  }
  m += "| estimator | jaw | cycles | mean | SD | p99 | max |\n|---|---|--:|--:|--:|--:|--:|\n";
  for (std::size_t jaw = 0; jaw < drv::kJawCount; ++jaw) {
    const AbsStats& a = r.zero_sensor[jaw];
    m += fmt::format("| sensor | {} | {} | {} | {} | {} | {} |\n", kJawName[jaw], a.count,
                     cell(a.mean, a.count), cell(a.sd, a.count), cell(a.p99, a.count), cell(a.max, a.count));
  }
  for (std::size_t s = 0; s < series.size(); ++s) {
    for (std::size_t jaw = 0; jaw < drv::kJawCount; ++jaw) {
      const AbsStats& a = r.series[s][jaw].zero_estimate;
      m +=
          fmt::format("| {} | {} | {} | {} | {} | {} | {} |\n", series[s].label, kJawName[jaw], a.count,
                      cell(a.mean, a.count), cell(a.sd, a.count), cell(a.p99, a.count), cell(a.max, a.count));
    }
  }
  m += "\n## Table II: estimation error\n\nStatistics of |estimate − truth| over the valid outputs with a "
       "truth "
       "[N]; ±3σ: share of those with |error| ≤ 3σ, σ = √(σ_out² + σ_truth²) (σ_out is the σ of the true "
       "force "
       "the estimator sends, σ_truth the truth's own noise: 0 for a simulator's noise-free truth, a sensor's "
       "noise estimated from its second differences); stale, OOD: share of all outputs flagged so.\n\n";
  m += "| estimator | jaw | valid | invalid | mean | SD | p99 | max | RMSE | ±3σ | stale | OOD |\n"
       "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|\n";
  for (std::size_t s = 0; s < series.size(); ++s) {
    for (std::size_t jaw = 0; jaw < drv::kJawCount; ++jaw) {
      const JawReport& x = r.series[s][jaw];
      const JawErrorStats& e = x.error;
      m += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", series[s].label,
                       kJawName[jaw], e.valid, e.invalid, cell(e.mean_n, e.valid), cell(e.sd_n, e.valid),
                       cell(e.p99_n, e.valid), cell(e.max_n, e.valid), cell(e.rmse_n, e.valid),
                       x.chi2_count > 0 ? fmt::format("{:.1f} %", 100.0 * e.within_3sigma) : "–",
                       share(x.stale, x.outputs), share(x.ood, x.outputs));
    }
  }
  m += "\n## Out-of-distribution flag\n\nOf the scored outputs with |error| > 3σ (σ as in Table II), the "
       "share flagged out of distribution (caught), and of those within ±3σ, the share flagged anyway (false "
       "flags). σ_truth: the truth's noise that σ was combined with.\n\n"
       "| estimator | jaw | beyond ±3σ | caught | false flags | σ_truth |\n|---|---|--:|--:|--:|--:|\n";
  for (std::size_t s = 0; s < series.size(); ++s) {
    for (std::size_t jaw = 0; jaw < drv::kJawCount; ++jaw) {
      const JawErrorStats& e = r.series[s][jaw].error;
      const bool known = r.series[s][jaw].chi2_count > 0;
      m += fmt::format("| {} | {} | {} | {} | {} | {} |\n", series[s].label, kJawName[jaw],
                       known ? std::to_string(e.beyond_3sigma) : "–",
                       known && e.beyond_3sigma > 0 ? fmt::format("{:.1f} %", 100.0 * e.oodCatchRate()) : "–",
                       known ? fmt::format("{:.2f} %", 100.0 * e.oodFalseFlagRate()) : "–",
                       cell(e.truth_noise_sd_n, e.valid));
    }
  }
  m += fmt::format(
      "\n## Table III: χ² calibration\n\nTotal variation distance between the histogram of e²/σ² (e = "
      "estimate − "
      "truth, σ the output's 1-σ; bins of {} over [0, {}) and one above) and the χ²(1) probability of each "
      "bin: 0 "
      "when the errors are distributed as the σ says, 1 when disjoint. The seed (RA-L 2017, Table III) "
      "reports "
      "\"the numerical difference\" without defining it; this is the definition used here. Mean e²/σ² is 1 "
      "when "
      "calibrated (< 1: σ too large).\n\n",
      kChi2BinWidth, kChi2HistMax);
  m += "| estimator | left | right | mean e²/σ² left | mean e²/σ² right |\n|---|--:|--:|--:|--:|\n";
  for (std::size_t s = 0; s < series.size(); ++s) {
    const JawReport& a = r.series[s][0];
    const JawReport& b = r.series[s][1];
    const auto d = [](const JawReport& x, double v) {
      return x.chi2_count > 0 ? fmt::format("{:.3f}", v) : std::string("– (no σ)");
    };
    m += fmt::format("| {} | {} | {} | {} | {} |\n", series[s].label, d(a, a.chi2_distance),
                     d(b, b.chi2_distance), d(a, a.chi2_mean), d(b, b.chi2_mean));
  }
  m += "\n## Figures\n\n";
  if (!figures_error.empty()) {
    m += fmt::format("Not drawn: {}. The script is figures/figures.gp.\n", figures_error);
  } else {
    for (const ReportSeries& S : series)
      m += fmt::format("![{0}: estimate, ±3σ and truth](figures/force_{0}.png)\n\n", S.label);
    m += "![error against the true force](figures/error_vs_force.png)\n\n";
    m += "![e²/σ² histogram against χ²(1)](figures/chi2.png)\n";
  }
  m += "\n## Files\n\n- `predictions.csv`: one row per cycle (cycle index from 0, log index, time from the "
       "first log's first frame [s] (pooled logs follow one another), sequence number, the estimators' "
       "inputs q_m [rad] and τ [N·m] of motors 0..3, truth and sensor "
       "[N]; per estimator and jaw the force, σ [N] and one 0/1 column per flag). Empty cells: no value (a "
       "stale "
       "cycle has no input, a capture may miss cycles, σ unknown).\n- `chi2_hist.csv`: the Table III "
       "histograms "
       "(share per bin) beside χ²(1).\n- `summary.json`: everything above, machine-readable.\n"
       "- `figures/figures.gp`: the gnuplot script that drew the figures.\n";
  drv::OutputFile f;
  if (!f.open(dir + "/report.md")) throw std::runtime_error(f.error());
  writeOrThrow(f, f.write(m));
  writeOrThrow(f, f.commit());
}

}  // namespace gripforce::cli
