// SPDX-License-Identifier: MIT
#pragma once
// The gripforce frame protocol (docs/protocol.md, config/gripforce.dbc): a pure codec, no I/O, no allocation.
// Every signal of the default protocol is described once, in the table signalTable() returns: the codec's
// byte offsets are looked up in it and its field widths checked against it at compile time, ProtocolConfig's
// default IDs and scales are checked against it, and tests/protocol_test.cpp compares config/gripforce.dbc
// and docs/protocol.md with it.
#include <array>
#include <cstddef>
#include <cstdint>

#include "drivers/can_frame.hpp"
#include "estimators/estimator.hpp"

namespace gripforce::drv {

inline constexpr std::size_t kMotorCount = est::kMotors;  ///< motor frames per cycle (IDs motor_base_id + i)
inline constexpr std::size_t kJawCount = est::kJaws;      ///< 0 left, 1 right
inline constexpr std::uint8_t kFrameDlc = 8;              ///< every protocol frame is classic CAN, DLC 8

enum class Jaw : std::uint8_t { kLeft = 0, kRight = 1 };

/// Flag bits of a force frame (byte 5), defined with the estimators' output flags. A consumer reads a force
/// as valid only if kValid is set.
namespace force_flags = est::est_flags;

/// Drive status bits of a motor frame (byte 7).
namespace motor_status {
inline constexpr std::uint8_t kEnabled = 1u << 0;
inline constexpr std::uint8_t kFault = 1u << 1;
}  // namespace motor_status

/// Whether any drive of a cycle reports bit1 fault (its readings are suspect).
[[nodiscard]] constexpr bool anyDriveFault(const std::array<std::uint8_t, est::kMotors>& status) {
  for (const std::uint8_t s : status) {
    if ((s & motor_status::kFault) != 0) return true;
  }
  return false;
}

/// Whether jaw `jaw`'s estimate may be sent as valid, given the drive status bytes of its cycle
/// (docs/protocol.md): no drive reports a fault (its readings are suspect), and the jaw's own drive is
/// enabled (a disabled drive makes no torque, so its torque says nothing about the grip). Other drives may be
/// disabled: their encoders still give position.
[[nodiscard]] constexpr bool jawInputsReady(const std::array<std::uint8_t, est::kMotors>& status,
                                            const est::InstrumentMap& instrument, std::size_t jaw) {
  return !anyDriveFault(status) &&
         (status[instrument.jaw_motor[jaw] % est::kMotors] & motor_status::kEnabled) != 0;
}

/// The protocol map. Defaults are the default protocol of docs/protocol.md; config/gripforced.toml overrides.
struct ProtocolConfig {
  std::uint32_t motor_base_id = 0x110;   ///< motor i reports on motor_base_id + i (11-bit)
  std::uint32_t sensor_id = 0x300;       ///< instrumented gripper force sensor (training/evaluation)
  std::uint32_t force_left_id = 0x210;   ///< estimated force, left jaw
  std::uint32_t force_right_id = 0x211;  ///< estimated force, right jaw
  double position_scale_rad = 1e-6;      ///< motor position [rad per bit]
  double torque_scale_nm = 1e-5;         ///< motor torque [N·m per bit]
  double force_scale_n = 1e-3;           ///< measured and estimated force [N per bit]
  double sigma_scale_n = 1e-3;           ///< estimated force 1-σ [N per bit]
  double latency_scale_us = 10.0;        ///< input-to-output latency [µs per bit]
  est::InstrumentMap instrument{};       ///< which motor drives each jaw and the wrist
};

/// One motor drive's report of one control cycle (IDs 0x110 + i).
struct MotorFeedback {
  std::uint8_t motor = 0;     ///< motor index 0..3
  double position_rad = 0.0;  ///< motor (capstan) position [rad]
  double torque_nm = 0.0;     ///< motor output torque [N·m]
  std::uint8_t sequence = 0;  ///< cycle sequence number, wraps at 256
  std::uint8_t status = 0;    ///< motor_status bits
};

/// Two frames of one motor and cycle that say the same: a repeat (e.g. a retransmission), not a conflict.
[[nodiscard]] constexpr bool sameReading(const MotorFeedback& a, const MotorFeedback& b) {
  return a.position_rad == b.position_rad && a.torque_nm == b.torque_nm && a.status == b.status;
}

/// The instrumented gripper's measured grip forces (ID 0x300).
struct SensorForce {
  std::array<double, kJawCount> force_n{};  ///< measured grip force left, right [N]
  std::uint8_t sequence = 0;                ///< sequence number of the motor cycle it belongs to
};

/// One jaw's estimate (IDs 0x210 left, 0x211 right).
struct ForceEstimate {
  double force_n = 0.0;       ///< estimated grip force [N]
  double sigma_n = -1.0;      ///< 1-σ uncertainty [N]; negative = unknown (0xFFFF on the wire)
  std::uint8_t sequence = 0;  ///< sequence number of the input cycle
  std::uint8_t flags = 0;     ///< force_flags bits
  est::EstimatorKind estimator = est::EstimatorKind::kNone;  ///< byte 6: which estimator produced it
  double latency_us = 0.0;  ///< input-to-output latency [µs], saturates at 255 bits
};

enum class FrameKind : std::uint8_t { kMotor, kSensor, kForce, kUnknown };

/// One signal of the default protocol: where it sits in its frame and how it scales. The codec, the DBC file
/// config/gripforce.dbc and docs/protocol.md all describe exactly this table (a test checks the DBC against
/// it).
struct SignalSpec {
  const char* message;      ///< DBC message name
  std::uint32_t id;         ///< default CAN ID (11-bit)
  const char* name;         ///< DBC signal name
  std::uint8_t start_byte;  ///< first byte (little-endian)
  std::uint8_t size_bytes;  ///< 1, 2 or 4
  bool is_signed;           ///< two's complement
  double scale;             ///< default physical value per bit
  const char* unit;         ///< physical unit ("" for counters and bit fields)
};

/// Motor frames 0x110..0x113 (4 signals each), sensor 0x300 (3), force 0x210/0x211 (6 each).
inline constexpr std::size_t kSignalCount = 4 * 4 + 3 + 2 * 6;
[[nodiscard]] const std::array<SignalSpec, kSignalCount>& signalTable();

enum class DecodeStatus : std::uint8_t {
  kOk,
  kUnknownId,    ///< not an ID of the protocol map
  kWrongDlc,     ///< length is not 8
  kRemoteFrame,  ///< RTR: carries no data
  kErrorFrame,   ///< CAN_ERR_FLAG: for the link supervisor, never data
  kExtendedId,   ///< 29-bit ID: the protocol is 11-bit only
  kFdFrame,      ///< CAN FD frame: the protocol is classic only
  kWrongKind,    ///< a valid protocol frame, but not of the kind asked for
};

[[nodiscard]] const char* toString(DecodeStatus status);

class Codec {
 public:
  explicit Codec(const ProtocolConfig& config = {});

  [[nodiscard]] const ProtocolConfig& config() const { return config_; }

  /// Which kind a frame is, after the checks common to all kinds (status kOk) or why it is rejected.
  [[nodiscard]] DecodeStatus classify(const CanFrame& frame, FrameKind& kind) const;

  [[nodiscard]] DecodeStatus decodeMotor(const CanFrame& frame, MotorFeedback& out) const;
  [[nodiscard]] DecodeStatus decodeSensor(const CanFrame& frame, SensorForce& out) const;
  [[nodiscard]] DecodeStatus decodeForce(const CanFrame& frame, Jaw& jaw, ForceEstimate& out) const;

  /// Encoders return true if a signal saturated (for force frames kClamped is then set in the frame).
  bool encodeMotor(const MotorFeedback& in, CanFrame& frame) const;
  bool encodeSensor(const SensorForce& in, CanFrame& frame) const;
  bool encodeForce(Jaw jaw, const ForceEstimate& in, CanFrame& frame) const;
  /// The same; flags_sent = the flag byte as it went into the frame (kValid cleared for NaN, kClamped added
  /// on saturation).
  bool encodeForce(Jaw jaw, const ForceEstimate& in, CanFrame& frame, std::uint8_t& flags_sent) const;
  /// Re-encodes the latency field of an encoded force frame (saturating at 255 bits), e.g. once the send time
  /// is known. Real-time: no allocation.
  void setForceLatency(CanFrame& frame, double latency_us) const noexcept;

 private:
  ProtocolConfig config_;
};

}  // namespace gripforce::drv
