// SPDX-License-Identifier: MIT
#include "drivers/protocol.hpp"

#include <cmath>
#include <limits>
#include <string_view>

namespace gripforce::drv {
namespace {

inline constexpr std::uint16_t kSigmaUnknown = 0xFFFF;
inline constexpr std::uint16_t kSigmaMax = 0xFFFE;  // largest σ that is not "unknown"

constexpr SignalSpec motorSignal(const char* message, std::uint32_t id, const char* name, std::uint8_t start,
                                 std::uint8_t size, bool is_signed, double scale, const char* unit) {
  return SignalSpec{message, id, name, start, size, is_signed, scale, unit};
}

#define GRIPFORCE_MOTOR_SIGNALS(msg, id)                       \
  motorSignal(msg, id, "Position", 0, 4, true, 1e-6, "rad"),   \
      motorSignal(msg, id, "Torque", 4, 2, true, 1e-5, "N.m"), \
      motorSignal(msg, id, "Sequence", 6, 1, false, 1.0, ""),  \
      motorSignal(msg, id, "Status", 7, 1, false, 1.0, "")
#define GRIPFORCE_FORCE_SIGNALS(msg, id)                         \
  motorSignal(msg, id, "Force", 0, 2, true, 1e-3, "N"),          \
      motorSignal(msg, id, "Sigma", 2, 2, false, 1e-3, "N"),     \
      motorSignal(msg, id, "Sequence", 4, 1, false, 1.0, ""),    \
      motorSignal(msg, id, "Flags", 5, 1, false, 1.0, ""),       \
      motorSignal(msg, id, "EstimatorId", 6, 1, false, 1.0, ""), \
      motorSignal(msg, id, "Latency", 7, 1, false, 10.0, "us")

constexpr std::array<SignalSpec, kSignalCount> kSignals{
    GRIPFORCE_MOTOR_SIGNALS("MotorRoll", 0x110),
    GRIPFORCE_MOTOR_SIGNALS("MotorWrist", 0x111),
    GRIPFORCE_MOTOR_SIGNALS("MotorJawLeft", 0x112),
    GRIPFORCE_MOTOR_SIGNALS("MotorJawRight", 0x113),
    motorSignal("GripSensor", 0x300, "ForceLeft", 0, 2, true, 1e-3, "N"),
    motorSignal("GripSensor", 0x300, "ForceRight", 2, 2, true, 1e-3, "N"),
    motorSignal("GripSensor", 0x300, "Sequence", 4, 1, false, 1.0, ""),
    GRIPFORCE_FORCE_SIGNALS("ForceLeft", 0x210),
    GRIPFORCE_FORCE_SIGNALS("ForceRight", 0x211),
};
#undef GRIPFORCE_MOTOR_SIGNALS
#undef GRIPFORCE_FORCE_SIGNALS

// The byte layout comes from the table: each offset below is looked up in kSignals by message and signal
// name, so the codec, the DBC and docs/protocol.md (both checked against the table by
// tests/protocol_test.cpp) cannot disagree. The codec reads each field with a fixed C++ type; checkField()
// holds the table to it.
constexpr std::size_t signalIndex(std::string_view message, std::string_view name) {
  for (std::size_t i = 0; i < kSignals.size(); ++i) {
    if (message == kSignals[i].message && name == kSignals[i].name) return i;
  }
  return kSignals.size();  // not found: the static_asserts below fail on it
}
constexpr bool checkField(std::size_t i, std::uint8_t size_bytes, bool is_signed) {
  return i < kSignals.size() && kSignals[i].size_bytes == size_bytes && kSignals[i].is_signed == is_signed &&
         kSignals[i].start_byte + size_bytes <= kFrameDlc;
}
constexpr const SignalSpec& spec(std::string_view message, std::string_view name) {
  return kSignals[signalIndex(message, name)];
}
constexpr std::uint8_t offsetOf(std::string_view message, std::string_view name) {
  return spec(message, name).start_byte;
}
// Every message of one kind shares one layout: the codec decodes all four motors and both jaws alike.
constexpr bool sameLayout(std::string_view a, std::string_view b) {
  for (const SignalSpec& s : kSignals) {
    if (a != s.message) continue;
    const std::size_t j = signalIndex(b, s.name);
    if (j == kSignals.size() || kSignals[j].start_byte != s.start_byte ||
        kSignals[j].size_bytes != s.size_bytes || kSignals[j].is_signed != s.is_signed)
      return false;
  }
  return true;
}
static_assert(sameLayout("MotorRoll", "MotorWrist") && sameLayout("MotorRoll", "MotorJawLeft") &&
              sameLayout("MotorRoll", "MotorJawRight") && sameLayout("ForceLeft", "ForceRight"));

namespace motor_layout {
inline constexpr int kPosition = offsetOf("MotorRoll", "Position");  // int32
inline constexpr int kTorque = offsetOf("MotorRoll", "Torque");      // int16
inline constexpr int kSequence = offsetOf("MotorRoll", "Sequence");  // uint8
inline constexpr int kStatus = offsetOf("MotorRoll", "Status");      // uint8
static_assert(checkField(signalIndex("MotorRoll", "Position"), 4, true) &&
              checkField(signalIndex("MotorRoll", "Torque"), 2, true) &&
              checkField(signalIndex("MotorRoll", "Sequence"), 1, false) &&
              checkField(signalIndex("MotorRoll", "Status"), 1, false));
}  // namespace motor_layout
namespace sensor_layout {
inline constexpr int kForceLeft = offsetOf("GripSensor", "ForceLeft");    // int16
inline constexpr int kForceRight = offsetOf("GripSensor", "ForceRight");  // int16
inline constexpr int kSequence = offsetOf("GripSensor", "Sequence");      // uint8
static_assert(checkField(signalIndex("GripSensor", "ForceLeft"), 2, true) &&
              checkField(signalIndex("GripSensor", "ForceRight"), 2, true) &&
              checkField(signalIndex("GripSensor", "Sequence"), 1, false));
static_assert(kForceRight == kForceLeft + 2, "encodeSensor writes the jaws' forces side by side");
}  // namespace sensor_layout
namespace force_layout {
inline constexpr int kForce = offsetOf("ForceLeft", "Force");            // int16
inline constexpr int kSigma = offsetOf("ForceLeft", "Sigma");            // uint16, 0xFFFF unknown
inline constexpr int kSequence = offsetOf("ForceLeft", "Sequence");      // uint8
inline constexpr int kFlags = offsetOf("ForceLeft", "Flags");            // uint8
inline constexpr int kEstimator = offsetOf("ForceLeft", "EstimatorId");  // uint8
inline constexpr int kLatency = offsetOf("ForceLeft", "Latency");        // uint8, saturating
static_assert(checkField(signalIndex("ForceLeft", "Force"), 2, true) &&
              checkField(signalIndex("ForceLeft", "Sigma"), 2, false) &&
              checkField(signalIndex("ForceLeft", "Sequence"), 1, false) &&
              checkField(signalIndex("ForceLeft", "Flags"), 1, false) &&
              checkField(signalIndex("ForceLeft", "EstimatorId"), 1, false) &&
              checkField(signalIndex("ForceLeft", "Latency"), 1, false));
}  // namespace force_layout

// ProtocolConfig's defaults are the table's IDs and scales (the table is the default protocol).
constexpr ProtocolConfig kDefaultProtocol{};
static_assert(kDefaultProtocol.motor_base_id == spec("MotorRoll", "Position").id &&
              kDefaultProtocol.sensor_id == spec("GripSensor", "Sequence").id &&
              kDefaultProtocol.force_left_id == spec("ForceLeft", "Force").id &&
              kDefaultProtocol.force_right_id == spec("ForceRight", "Force").id);
static_assert(spec("MotorJawRight", "Position").id == kDefaultProtocol.motor_base_id + kMotorCount - 1);
static_assert(kDefaultProtocol.position_scale_rad == spec("MotorRoll", "Position").scale &&
              kDefaultProtocol.torque_scale_nm == spec("MotorRoll", "Torque").scale &&
              kDefaultProtocol.force_scale_n == spec("GripSensor", "ForceLeft").scale &&
              kDefaultProtocol.force_scale_n == spec("ForceLeft", "Force").scale &&
              kDefaultProtocol.sigma_scale_n == spec("ForceLeft", "Sigma").scale &&
              kDefaultProtocol.latency_scale_us == spec("ForceLeft", "Latency").scale);

void putLe(CanFrame& f, int at, std::uint32_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) f.data[at + i] = static_cast<std::uint8_t>(v >> (8 * i));
}
std::uint32_t getLe(const CanFrame& f, int at, int bytes) {
  std::uint32_t v = 0;
  for (int i = 0; i < bytes; ++i) v |= static_cast<std::uint32_t>(f.data[at + i]) << (8 * i);
  return v;
}

/// Round value/scale to the nearest integer in [lo, hi]; NaN maps to 0. Sets saturated on overflow or NaN.
std::int64_t quantise(double value, double scale, std::int64_t lo, std::int64_t hi, bool& saturated) {
  const double q = std::nearbyint(value / scale);
  if (std::isnan(q)) {
    saturated = true;
    return 0;
  }
  if (q < static_cast<double>(lo)) {
    saturated = true;
    return lo;
  }
  if (q > static_cast<double>(hi)) {
    saturated = true;
    return hi;
  }
  return static_cast<std::int64_t>(q);
}

void startFrame(CanFrame& frame, std::uint32_t id) {
  frame = CanFrame{};
  frame.id = id & CAN_SFF_MASK;
  frame.len = kFrameDlc;
}

}  // namespace

const std::array<SignalSpec, kSignalCount>& signalTable() { return kSignals; }

const char* toString(DecodeStatus status) {
  switch (status) {
    case DecodeStatus::kOk:
      return "ok";
    case DecodeStatus::kUnknownId:
      return "unknown ID";
    case DecodeStatus::kWrongDlc:
      return "wrong DLC (protocol frames have 8 bytes)";
    case DecodeStatus::kRemoteFrame:
      return "remote (RTR) frame";
    case DecodeStatus::kErrorFrame:
      return "error frame";
    case DecodeStatus::kExtendedId:
      return "29-bit ID (protocol is 11-bit)";
    case DecodeStatus::kFdFrame:
      return "CAN FD frame (protocol is classic CAN)";
    case DecodeStatus::kWrongKind:
      return "frame of another kind";
  }
  return "?";
}

Codec::Codec(const ProtocolConfig& config) : config_(config) {}

DecodeStatus Codec::classify(const CanFrame& frame, FrameKind& kind) const {
  kind = FrameKind::kUnknown;
  // Order matters: an error frame also carries flag bits that would read as an extended ID.
  if (frame.isError()) return DecodeStatus::kErrorFrame;
  if (frame.isRemote()) return DecodeStatus::kRemoteFrame;
  if (frame.is_fd) return DecodeStatus::kFdFrame;
  if (frame.isExtended()) return DecodeStatus::kExtendedId;
  const std::uint32_t id = frame.rawId();
  if (id >= config_.motor_base_id && id < config_.motor_base_id + kMotorCount) {
    kind = FrameKind::kMotor;
  } else if (id == config_.sensor_id) {
    kind = FrameKind::kSensor;
  } else if (id == config_.force_left_id || id == config_.force_right_id) {
    kind = FrameKind::kForce;
  } else {
    return DecodeStatus::kUnknownId;
  }
  if (frame.len != kFrameDlc) return DecodeStatus::kWrongDlc;
  return DecodeStatus::kOk;
}

DecodeStatus Codec::decodeMotor(const CanFrame& frame, MotorFeedback& out) const {
  FrameKind kind{};
  const DecodeStatus s = classify(frame, kind);
  if (s != DecodeStatus::kOk) return s;
  if (kind != FrameKind::kMotor) return DecodeStatus::kWrongKind;
  out.motor = static_cast<std::uint8_t>(frame.rawId() - config_.motor_base_id);
  out.position_rad =
      static_cast<std::int32_t>(getLe(frame, motor_layout::kPosition, 4)) * config_.position_scale_rad;
  out.torque_nm = static_cast<std::int16_t>(getLe(frame, motor_layout::kTorque, 2)) * config_.torque_scale_nm;
  out.sequence = frame.data[motor_layout::kSequence];
  out.status = frame.data[motor_layout::kStatus];
  return DecodeStatus::kOk;
}

DecodeStatus Codec::decodeSensor(const CanFrame& frame, SensorForce& out) const {
  FrameKind kind{};
  const DecodeStatus s = classify(frame, kind);
  if (s != DecodeStatus::kOk) return s;
  if (kind != FrameKind::kSensor) return DecodeStatus::kWrongKind;
  out.force_n[0] =
      static_cast<std::int16_t>(getLe(frame, sensor_layout::kForceLeft, 2)) * config_.force_scale_n;
  out.force_n[1] =
      static_cast<std::int16_t>(getLe(frame, sensor_layout::kForceRight, 2)) * config_.force_scale_n;
  out.sequence = frame.data[sensor_layout::kSequence];
  return DecodeStatus::kOk;
}

DecodeStatus Codec::decodeForce(const CanFrame& frame, Jaw& jaw, ForceEstimate& out) const {
  FrameKind kind{};
  const DecodeStatus s = classify(frame, kind);
  if (s != DecodeStatus::kOk) return s;
  if (kind != FrameKind::kForce) return DecodeStatus::kWrongKind;
  jaw = frame.rawId() == config_.force_left_id ? Jaw::kLeft : Jaw::kRight;
  out.force_n = static_cast<std::int16_t>(getLe(frame, force_layout::kForce, 2)) * config_.force_scale_n;
  const auto sigma = static_cast<std::uint16_t>(getLe(frame, force_layout::kSigma, 2));
  out.sigma_n = sigma == kSigmaUnknown ? -1.0 : sigma * config_.sigma_scale_n;
  out.sequence = frame.data[force_layout::kSequence];
  out.flags = frame.data[force_layout::kFlags];
  out.estimator = static_cast<est::EstimatorKind>(frame.data[force_layout::kEstimator]);
  out.latency_us = frame.data[force_layout::kLatency] * config_.latency_scale_us;
  return DecodeStatus::kOk;
}

bool Codec::encodeMotor(const MotorFeedback& in, CanFrame& frame) const {
  startFrame(frame, config_.motor_base_id + (in.motor % kMotorCount));
  bool sat = in.motor >= kMotorCount;
  const auto pos =
      quantise(in.position_rad, config_.position_scale_rad, std::numeric_limits<std::int32_t>::min(),
               std::numeric_limits<std::int32_t>::max(), sat);
  const auto tau = quantise(in.torque_nm, config_.torque_scale_nm, std::numeric_limits<std::int16_t>::min(),
                            std::numeric_limits<std::int16_t>::max(), sat);
  putLe(frame, motor_layout::kPosition, static_cast<std::uint32_t>(pos), 4);
  putLe(frame, motor_layout::kTorque, static_cast<std::uint32_t>(tau), 2);
  frame.data[motor_layout::kSequence] = in.sequence;
  frame.data[motor_layout::kStatus] = in.status;
  return sat;
}

bool Codec::encodeSensor(const SensorForce& in, CanFrame& frame) const {
  startFrame(frame, config_.sensor_id);
  bool sat = false;
  for (std::size_t j = 0; j < kJawCount; ++j) {
    const auto f = quantise(in.force_n[j], config_.force_scale_n, std::numeric_limits<std::int16_t>::min(),
                            std::numeric_limits<std::int16_t>::max(), sat);
    putLe(frame, sensor_layout::kForceLeft + 2 * static_cast<int>(j), static_cast<std::uint32_t>(f), 2);
  }
  frame.data[sensor_layout::kSequence] = in.sequence;
  return sat;
}

bool Codec::encodeForce(Jaw jaw, const ForceEstimate& in, CanFrame& frame) const {
  std::uint8_t flags_sent = 0;
  return encodeForce(jaw, in, frame, flags_sent);
}

bool Codec::encodeForce(Jaw jaw, const ForceEstimate& in, CanFrame& frame, std::uint8_t& flags_sent) const {
  startFrame(frame, jaw == Jaw::kLeft ? config_.force_left_id : config_.force_right_id);
  bool sat = false;
  const auto f = quantise(in.force_n, config_.force_scale_n, std::numeric_limits<std::int16_t>::min(),
                          std::numeric_limits<std::int16_t>::max(), sat);
  std::uint8_t flags = in.flags;
  if (std::isnan(in.force_n)) flags &= static_cast<std::uint8_t>(~force_flags::kValid);  // NaN is never valid
  std::uint16_t sigma = kSigmaUnknown;
  if (std::isnan(in.sigma_n)) {
    // Unknown, not overflow: the field has a code for it.
  } else if (in.sigma_n >= 0.0) {
    sigma = static_cast<std::uint16_t>(quantise(in.sigma_n, config_.sigma_scale_n, 0, kSigmaMax, sat));
  }
  if (sat) flags |= force_flags::kClamped;
  putLe(frame, force_layout::kForce, static_cast<std::uint32_t>(f), 2);
  putLe(frame, force_layout::kSigma, sigma, 2);
  frame.data[force_layout::kSequence] = in.sequence;
  frame.data[force_layout::kFlags] = flags;
  frame.data[force_layout::kEstimator] = static_cast<std::uint8_t>(in.estimator);
  setForceLatency(frame, in.latency_us);
  flags_sent = flags;
  return sat;
}

void Codec::setForceLatency(CanFrame& frame, double latency_us) const noexcept {
  // Latency saturates at 255 by definition of the field (docs/protocol.md); it is not a clamped force.
  bool latency_sat = false;
  frame.data[force_layout::kLatency] =
      static_cast<std::uint8_t>(quantise(latency_us, config_.latency_scale_us, 0, 255, latency_sat));
}

}  // namespace gripforce::drv
