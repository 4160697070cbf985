// Links and runs the runtime without the application: a stepped loop of 100 samples on a DAQ that
// reads rest and a law that holds 0 V. Exit code 0 when the loop ends by its duration with the
// outputs at rest. Built with the runtime, so an arrow from the runtime to the application shows
// up as a link error here.

#include <array>
#include <cstdio>
#include <span>
#include <string_view>

#include "flexctl/config/config.hpp"
#include "flexctl/runtime/law.hpp"
#include "flexctl/runtime/loop.hpp"

namespace {

using flexctl::hal::DaqInputs;
using flexctl::hal::IoStatus;

class RestDaq final : public flexctl::hal::Daq {
 public:
  RestDaq() : flexctl::hal::Daq(flexctl::hal::AmplifiersParams{}) {}

 protected:
  IoStatus do_read(DaqInputs& in) noexcept override {
    in.v_theta_v = 0.0;
    in.v_vib_v = 0.0;
    return IoStatus::kOk;
  }
  IoStatus do_write(double motor, double pzt, double& motor_applied,
                    double& pzt_applied) noexcept override {
    motor_applied = motor;
    pzt_applied = pzt;
    return IoStatus::kOk;
  }
};

class HoldLaw final : public flexctl::runtime::CycleLaw {
 public:
  void reset(const flexctl::mpc::Vec2&, const flexctl::mpc::Vec2&) noexcept override {}
  flexctl::runtime::LawOutcome update(const flexctl::mpc::Vec2&,
                                      flexctl::mpc::Vec2& u) noexcept override {
    u = {0.0, 0.0};
    return {};
  }
  void commit(const flexctl::mpc::Vec2&) noexcept override {}
  std::span<const std::string_view> status_names() const noexcept override { return kNames; }

 private:
  static constexpr std::array<std::string_view, 1> kNames = {"hold"};
};

}  // namespace

int main() {
  const flexctl::config::Config cfg;
  RestDaq daq;
  HoldLaw law;
  flexctl::runtime::RunOptions options;
  options.mode = flexctl::runtime::LoopMode::kStepped;
  options.cycles = 100;
  options.handle_signals = false;
  flexctl::runtime::RtLoop loop(daq, law, cfg.loop, cfg.supervisor, cfg.telemetry, {}, options);
  loop.arm();
  loop.start();
  const flexctl::runtime::LoopExit exit = loop.wait();
  const bool ok =
      exit == flexctl::runtime::LoopExit::kDurationElapsed && loop.stats().cycles == 100;
  std::printf("runtime link check: %s\n", ok ? "ok" : "FAILED");
  return ok ? 0 : 1;
}
