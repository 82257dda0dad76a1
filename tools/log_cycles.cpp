// SPDX-License-Identifier: MIT
#include "tools/log_cycles.hpp"

#include <algorithm>
#include <array>
#include <cstdint>
#include <stdexcept>

namespace gripforce::cli {

est::CycleInput RecordedCycle::input(double dt_s) const {
  est::CycleInput in;
  for (std::size_t i = 0; i < drv::kMotorCount; ++i) {
    in.position_rad[i] = position_rad[i];
    in.torque_nm[i] = torque_nm[i];
  }
  in.dt_s = dt_s;
  return in;
}

bool RecordedCycle::usable() const {
  return complete() && motors_conflicting == 0 && !drv::anyDriveFault(status);
}

std::size_t Recording::completeCycles() const {
  return static_cast<std::size_t>(
      std::count_if(cycles.begin(), cycles.end(), [](const auto& c) { return c.complete(); }));
}

std::size_t Recording::cyclesWithForce() const {
  return static_cast<std::size_t>(
      std::count_if(cycles.begin(), cycles.end(), [](const auto& c) { return c.usable() && c.has_force; }));
}

double Recording::medianCyclePeriod_s() const {
  std::vector<double> dt;
  std::int64_t last = -1;
  for (const auto& c : cycles) {
    if (!c.complete()) continue;
    if (last >= 0) dt.push_back(static_cast<double>(c.time_us - last) * 1e-6);
    last = c.time_us;
  }
  if (dt.empty()) return 0.0;
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  return dt[dt.size() / 2];
}

Recording pairCycles(const std::vector<drv::CandumpRecord>& records, const drv::ProtocolConfig& protocol) {
  const drv::Codec codec(protocol);
  Recording rec;
  // Most recent cycle index of each sequence number (or none).
  std::array<std::size_t, 256> latest;
  latest.fill(SIZE_MAX);
  auto recent = [&](std::uint8_t seq) -> RecordedCycle* {
    const std::size_t i = latest[seq];
    if (i == SIZE_MAX || rec.cycles.size() - i > kPairingWindowCycles) return nullptr;
    return &rec.cycles[i];
  };
  for (const auto& r : records) {
    ++rec.frames;
    drv::FrameKind kind{};
    if (const drv::DecodeStatus st = codec.classify(r.frame, kind); st != drv::DecodeStatus::kOk) {
      ++rec.rejected_frames;
      if (st != drv::DecodeStatus::kUnknownId) continue;
      const std::uint32_t id = r.frame.rawId();
      const auto at = std::lower_bound(rec.unknown_ids.begin(), rec.unknown_ids.end(), id);
      if (at == rec.unknown_ids.end() || *at != id) {
        if (rec.unknown_ids.size() < kMaxListedUnknownIds) {
          rec.unknown_ids.insert(at, id);
        } else {
          rec.more_unknown_ids = true;
        }
      }
      continue;
    }
    if (kind == drv::FrameKind::kMotor) {
      drv::MotorFeedback m;
      if (codec.decodeMotor(r.frame, m) != drv::DecodeStatus::kOk) {
        ++rec.rejected_frames;
        continue;
      }
      RecordedCycle* c = recent(m.sequence);
      const auto bit = static_cast<std::uint8_t>(1u << m.motor);
      if (c != nullptr && (c->motors_seen & bit) != 0) {
        // Either a duplicate in this cycle or a new cycle of the same sequence: a new cycle only if this one
        // is complete (the counter went round), else a duplicate.
        if (!c->complete()) {
          ++rec.duplicate_frames;
          const drv::MotorFeedback first{m.motor, c->position_rad[m.motor], c->torque_nm[m.motor], m.sequence,
                                         c->status[m.motor]};
          if (!drv::sameReading(first, m)) c->motors_conflicting |= bit;
          continue;
        }
        c = nullptr;
      }
      if (c == nullptr) {
        rec.cycles.emplace_back();
        c = &rec.cycles.back();
        c->time_us = r.frame.time_us;
        c->sequence = m.sequence;
        latest[m.sequence] = rec.cycles.size() - 1;
      }
      c->motors_seen |= bit;
      c->position_rad[m.motor] = m.position_rad;
      c->torque_nm[m.motor] = m.torque_nm;
      c->status[m.motor] = m.status;
    } else if (kind == drv::FrameKind::kSensor) {
      drv::SensorForce s;
      if (codec.decodeSensor(r.frame, s) != drv::DecodeStatus::kOk) {
        ++rec.rejected_frames;
        continue;
      }
      RecordedCycle* c = recent(s.sequence);
      if (c == nullptr || c->has_force) {
        ++rec.orphan_sensor_frames;
        continue;
      }
      c->has_force = true;
      c->measured_force_n = s.force_n;
    } else {
      ++rec.force_frames;
    }
  }
  return rec;
}

Recording loadRecording(const std::string& path, const drv::ProtocolConfig& protocol) {
  drv::CandumpReader reader;
  if (!reader.open(path)) throw std::runtime_error(reader.error());
  std::vector<drv::CandumpRecord> records;
  drv::CandumpRecord r;
  while (reader.next(r)) records.push_back(r);
  if (reader.failed()) throw std::runtime_error(reader.error());
  Recording rec = pairCycles(records, protocol);
  rec.dropped_frames = reader.droppedFrames();
  return rec;
}

}  // namespace gripforce::cli
