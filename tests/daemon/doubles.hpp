#pragma once

// Test doubles of the loop's collaborators: a scripted DAQ with a tiny integrating plant and
// fault injection at the N-th call, and a proportional scheme with scripted outcomes. Both are
// allocation-free per sample (the write log is reserved up front).

#include <time.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "flexctl/hal/daq.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/scheme_law.hpp"

namespace flexctl::runtime::test {

/// What a ScriptedDaq injects, by 1-based call number (0 = never).
struct DaqScript {
  std::uint64_t fail_read_at = 0;  ///< this read and later return `read_failure`
  hal::IoStatus read_failure = hal::IoStatus::kReadError;
  std::uint64_t fail_write_at = 0;  ///< this write (not make_safe) returns kWriteError
  /// From this non-zero write on, every write fails, 0 V included, and the outputs keep what they
  /// last got (a card that stopped taking writes, like the sim's write_error fault).
  std::uint64_t dead_outputs_from = 0;
  std::uint64_t nan_theta_at = 0;   ///< theta reads NaN from this read on
  std::uint64_t rail_theta_at = 0;  ///< theta sits at the rail from this read on
  std::uint64_t stuck_from = 0;     ///< both inputs freeze from this read on
  std::uint64_t theta_jump_at = 0;  ///< theta reads `theta_jump_v` from this read on
  double theta_jump_v = 0.0;
  std::uint64_t vib_jump_at = 0;  ///< vibration reads `vib_jump_v` from this read on
  double vib_jump_v = 0.0;
  std::uint64_t slow_read_from = 0;  ///< reads sleep `slow_read_ns` from this one on
  std::int64_t slow_read_ns = 0;
};

/// Rail of the simulated 16-bit +-10 V input [V].
inline constexpr double kRailV = 10.0;

/// One write that reached the backend (write or make_safe), at the DAQ side [V].
struct WriteEntry {
  std::uint64_t after_read = 0;  ///< reads done when it happened (sample k = read k + 1)
  double motor_daq_v = 0.0;
  double pzt_daq_v = 0.0;
};

/// A DAQ whose theta integrates the motor voltage (like the rig's hub) and whose vibration
/// signal follows the PZT voltage through a first-order lag, plus optional deterministic noise.
class ScriptedDaq final : public hal::Daq {
 public:
  explicit ScriptedDaq(DaqScript script = {}, double noise_v = 0.0,
                       std::size_t log_capacity = 1u << 17)
      : hal::Daq(hal::AmplifiersParams{}), script_(script), noise_v_(noise_v) {
    log_.reserve(log_capacity);
  }

  [[nodiscard]] std::uint64_t reads() const noexcept { return reads_; }
  [[nodiscard]] std::uint64_t writes() const noexcept { return writes_; }
  [[nodiscard]] const std::vector<WriteEntry>& log() const noexcept { return log_; }
  [[nodiscard]] double theta_v() const noexcept { return theta_v_; }

 protected:
  hal::IoStatus do_read(hal::DaqInputs& in) noexcept override {
    ++reads_;
    const std::uint64_t n = reads_;
    if (script_.slow_read_from != 0 && n >= script_.slow_read_from) {
      timespec ts{0, static_cast<long>(script_.slow_read_ns)};
      nanosleep(&ts, nullptr);
    }
    if (script_.fail_read_at != 0 && n >= script_.fail_read_at) return script_.read_failure;
    const bool frozen = script_.stuck_from != 0 && n >= script_.stuck_from;
    if (!frozen) {
      // Hub: V_theta rate per motor volt of the paper's rig, k_theta k_u / B_m ~ 0.025 V/s/V.
      theta_v_ += 0.025 * motor_v_ * kTs;
      vib_v_ += (0.01 * pzt_v_ - vib_v_) * 0.1;
      in.v_theta_v = theta_v_ + noise();
      in.v_vib_v = vib_v_ + noise();
      frozen_theta_ = in.v_theta_v;
      frozen_vib_ = in.v_vib_v;
    } else {
      in.v_theta_v = frozen_theta_;
      in.v_vib_v = frozen_vib_;
    }
    if (script_.theta_jump_at != 0 && n >= script_.theta_jump_at)
      in.v_theta_v = script_.theta_jump_v;
    if (script_.vib_jump_at != 0 && n >= script_.vib_jump_at) in.v_vib_v = script_.vib_jump_v;
    if (script_.nan_theta_at != 0 && n >= script_.nan_theta_at) {
      in.v_theta_v = std::numeric_limits<double>::quiet_NaN();
    }
    if (script_.rail_theta_at != 0 && n >= script_.rail_theta_at) {
      in.v_theta_v = kRailV;
      in.theta_saturated = true;
    }
    return hal::IoStatus::kOk;
  }

  hal::IoStatus do_write(double motor_daq_v, double pzt_daq_v, double& motor_applied,
                         double& pzt_applied) noexcept override {
    const bool is_zero = motor_daq_v == 0.0 && pzt_daq_v == 0.0;
    if (!is_zero) ++writes_;
    if (log_.size() < log_.capacity()) log_.push_back({reads_, motor_daq_v, pzt_daq_v});
    if (script_.dead_outputs_from != 0 && writes_ >= script_.dead_outputs_from) {
      motor_applied = motor_v_ / amplifiers().motor.gain_v_per_v;
      pzt_applied = pzt_v_ / amplifiers().pzt.gain_v_per_v;
      return hal::IoStatus::kWriteError;
    }
    if (!is_zero && script_.fail_write_at != 0 && writes_ == script_.fail_write_at) {
      motor_applied = 0.0;
      pzt_applied = 0.0;
      return hal::IoStatus::kWriteError;
    }
    motor_v_ = motor_daq_v * amplifiers().motor.gain_v_per_v;
    pzt_v_ = pzt_daq_v * amplifiers().pzt.gain_v_per_v;
    motor_applied = motor_daq_v;
    pzt_applied = pzt_daq_v;
    return hal::IoStatus::kOk;
  }

 private:
  static constexpr double kTs = 0.01;

  double noise() noexcept {
    if (noise_v_ == 0.0) return 0.0;
    // xorshift64: deterministic, allocation-free, uniform in [-noise_v, noise_v].
    rng_ ^= rng_ << 13;
    rng_ ^= rng_ >> 7;
    rng_ ^= rng_ << 17;
    const double u = static_cast<double>(rng_ >> 11) * 0x1.0p-53;
    return noise_v_ * (2.0 * u - 1.0);
  }

  DaqScript script_;
  double noise_v_;
  std::uint64_t rng_ = 0x9E3779B97F4A7C15ull;
  std::uint64_t reads_ = 0;
  std::uint64_t writes_ = 0;  // non-zero writes only (make_safe is not counted)
  double theta_v_ = 0.0;
  double vib_v_ = 0.0;
  double motor_v_ = 0.0;
  double pzt_v_ = 0.0;
  double frozen_theta_ = 0.0;
  double frozen_vib_ = 0.0;
  std::vector<WriteEntry> log_;
};

/// What a ProportionalScheme does, by 1-based update number (0 = never).
struct SchemeScript {
  std::uint64_t nan_at = 0;                ///< this update returns a NaN motor move
  std::uint64_t iteration_limit_from = 0;  ///< from this update on, status kIterationLimit
  std::uint64_t nonfinite_input_at = 0;    ///< this update reports kNonFiniteInput
};

/// u_m = kp (theta_sp - y0), u_p = -kv y1: enough to drive the scripted DAQ and never zero
/// while the setpoint is away from the measurement. It converts to its own SchemeLaw, so a test
/// hands it to a cycle or a loop as the law.
class ProportionalScheme final : public mpc::Scheme {
 public:
  explicit ProportionalScheme(double theta_sp_v = 0.5, double kp = 40.0, double kv = 10.0,
                              SchemeScript script = {})
      : sp_(theta_sp_v), kp_(kp), kv_(kv), script_(script) {}

  void reset(const mpc::Vec2& y, const mpc::Vec2& u_held) noexcept override {
    ++resets_;
    reset_y_ = y;
    reset_u_ = u_held;
  }
  mpc::DmcStatus update(const mpc::Vec2& y, mpc::Vec2& u) noexcept override {
    ++updates_;
    u = {kp_ * (sp_ - y[0]), -kv_ * y[1]};
    if (script_.nan_at != 0 && updates_ == script_.nan_at) {
      u[0] = std::numeric_limits<double>::quiet_NaN();
    }
    if (script_.nonfinite_input_at != 0 && updates_ == script_.nonfinite_input_at) {
      return mpc::DmcStatus::kNonFiniteInput;
    }
    if (script_.iteration_limit_from != 0 && updates_ >= script_.iteration_limit_from) {
      return mpc::DmcStatus::kIterationLimit;
    }
    return mpc::DmcStatus::kUnconstrained;
  }
  void commit(const mpc::Vec2& u_applied) noexcept override {
    ++commits_;
    last_commit_ = u_applied;
  }
  void set_setpoint(double theta_sp_v) noexcept override { sp_ = theta_sp_v; }
  [[nodiscard]] mpc::SchemeKind kind() const noexcept override { return mpc::SchemeKind::kMP; }
  [[nodiscard]] double hessian_condition() const noexcept override { return 1.0; }

  // NOLINTNEXTLINE(google-explicit-constructor): the double stands in for the law it drives.
  operator runtime::CycleLaw&() noexcept { return law_; }

  [[nodiscard]] std::uint64_t resets() const noexcept { return resets_; }
  [[nodiscard]] std::uint64_t updates() const noexcept { return updates_; }
  [[nodiscard]] std::uint64_t commits() const noexcept { return commits_; }
  [[nodiscard]] const mpc::Vec2& reset_y() const noexcept { return reset_y_; }
  [[nodiscard]] const mpc::Vec2& reset_u() const noexcept { return reset_u_; }
  [[nodiscard]] const mpc::Vec2& last_commit() const noexcept { return last_commit_; }

 private:
  double sp_;
  double kp_;
  double kv_;
  SchemeScript script_;
  std::uint64_t resets_ = 0;
  std::uint64_t updates_ = 0;
  std::uint64_t commits_ = 0;
  mpc::Vec2 reset_y_{};
  mpc::Vec2 reset_u_{};
  mpc::Vec2 last_commit_{};
  runtime::SchemeLaw law_{*this};
};

/// The DAQ-side outputs after the last write: both 0 V?
[[nodiscard]] inline bool last_write_is_zero(const ScriptedDaq& daq) {
  return !daq.log().empty() && daq.log().back().motor_daq_v == 0.0 &&
         daq.log().back().pzt_daq_v == 0.0;
}

/// Outputs at 0 V from the sample of read `read_no` on: the last write of that sample is 0 V
/// and every later write too. With `strict`, no non-zero write happened in that sample at all
/// (the fault was caught before the write); without, a failed non-zero write may precede the
/// zeroing (a write fault).
[[nodiscard]] inline bool zero_from_read(const ScriptedDaq& daq, std::uint64_t read_no,
                                         bool strict = true) {
  bool zero_last = false;
  bool seen = false;
  for (const WriteEntry& w : daq.log()) {
    if (w.after_read < read_no) continue;
    const bool zero = w.motor_daq_v == 0.0 && w.pzt_daq_v == 0.0;
    if (!zero && (strict || w.after_read > read_no)) return false;
    zero_last = zero;
    seen = true;
  }
  return seen && zero_last;
}

}  // namespace flexctl::runtime::test
