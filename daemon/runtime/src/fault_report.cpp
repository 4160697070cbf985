#include "flexctl/runtime/fault_report.hpp"

#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "flexctl/mpc/text.hpp"
#include "flexctl/runtime/telemetry.hpp"
#include "flexctl/runtime/telemetry_csv.hpp"
#include "flexctl/version.hpp"

namespace flexctl::runtime {

using text::num;

namespace {}  // namespace

FaultReport make_fault_report(const ControlCycle& cycle, std::string detail) {
  FaultReport r;
  r.info = cycle.supervisor().fault_info();
  r.sample = cycle.fault_sample();
  r.t_s = cycle.fault_t_s();
  r.state_before = cycle.state_before_fault();
  r.detail = std::move(detail);
  r.cycles = cycle.history().snapshot();
  r.law_status_names = cycle.law_status_names();
  return r;
}

namespace {

const CycleRecord* faulted_cycle(const FaultReport& r) noexcept {
  for (auto it = r.cycles.rbegin(); it != r.cycles.rend(); ++it) {
    if (it->sample == r.sample) return &*it;
  }
  return nullptr;
}

}  // namespace

bool outputs_zeroed(const FaultReport& r) noexcept {
  // A fault from outside the cycle (the loop wrapper's exception path) has no record of its
  // own; the trip wrote 0 V.
  const CycleRecord* c = faulted_cycle(r);
  return c == nullptr || (c->u_applied[0] == 0.0 && c->u_applied[1] == 0.0);
}

std::string describe(const FaultInfo& i) {
  const std::string name(to_string(i.fault));
  const std::string ch(to_string(i.channel));
  const std::string io(hal::to_string(i.io));
  switch (i.fault) {
    case Fault::kNone:
      return name;
    case Fault::kSensorRail:
      return name + ": " + ch + " input at the ADC rail (reading " + num(i.value) + " V)";
    case Fault::kSensorStuck:
      return name + ": " + ch + " input read " + num(i.value) + " V in " + std::to_string(i.count) +
             " consecutive samples";
    case Fault::kNonFiniteInput:
      return name + ": " + ch + " input is " + num(i.value);
    case Fault::kAngleLimit:
      return name + ": |theta| = " + num(std::abs(i.value)) + " deg exceeds " + num(i.limit) +
             " deg (supervisor.theta_limit_deg)";
    case Fault::kVibrationLimit:
      return name + ": |vibration signal| = " + num(std::abs(i.value)) + " V exceeds " +
             num(i.limit) + " V (supervisor.vibration_limit_v)";
    case Fault::kDaqReadError:
    case Fault::kDaqWriteError:
    case Fault::kDaqTimeout:
      return name + ": DAQ returned " + io;
    case Fault::kOverrunBurst:
      return name + ": " + std::to_string(i.count) +
             " overruns in a row (wake later than one period; loop.overrun_burst " + num(i.limit) +
             ")";
    case Fault::kNonFiniteOutput:
      return name + ": controller output is " + num(i.value);
    case Fault::kQpIterationBurst:
      return name + ": " + std::to_string(i.count) +
             " QP iteration limits in a row (supervisor.qp_iteration_limit_burst " + num(i.limit) +
             ")";
    case Fault::kInternalError:
      return name + ": exception in the loop thread";
    case Fault::kTravelLimit:
      if (!std::isfinite(i.value)) return name + ": theta is " + num(i.value) + " (not a number)";
      return name + ": |theta| = " + num(std::abs(i.value)) + " deg exceeds " + num(i.limit) +
             " deg (identification.travel_limit_deg)";
    case Fault::kTelemetryWrite:
      return name + ": the telemetry CSV could not be written (" +
             std::strerror(static_cast<int>(i.count)) +
             "); it ends on the last whole row written before";
  }
  return name;
}

std::string format_fault_report(const FaultReport& r, bool theta_is_truth) {
  std::string s = "# flexctl fault report\n";
  s += std::string("# version: ") + kVersion + ", git_revision: " + kGitRevision + "\n";
  s += "# written: " + utc_timestamp() + "\n";
  s += "fault: " + std::string(to_string(r.info.fault)) + "\n";
  s += "description: " + describe(r.info) + "\n";
  if (!r.detail.empty()) s += "detail: " + r.detail + "\n";
  s += "sample: " + std::to_string(r.sample) + "\n";
  s += "t_s: " + num(r.t_s) + "\n";
  s += "state_before: " + std::string(to_string(r.state_before)) + "\n";
  if (outputs_zeroed(r)) {
    s += "outputs: 0 V written to every output in sample " + std::to_string(r.sample) + "\n";
  } else {
    const CycleRecord& c = *faulted_cycle(r);
    s += "outputs: writing 0 V failed in sample " + std::to_string(r.sample) + " (" +
         std::string(hal::to_string(c.write_status)) + "); the outputs may still be driven (v_m " +
         num(c.u_applied[0]) + " V, v_p " + num(c.u_applied[1]) +
         " V; nan: unknown): switch the amplifiers off or run flexctl safe-outputs\n";
  }
  s += "cycles: " + std::to_string(r.cycles.size()) + " (oldest first)\n";
  s += csv_header_row();
  s += '\n';
  std::array<char, kMaxCsvRowChars> row{};
  for (const CycleRecord& rec : r.cycles) {
    const std::size_t n = format_csv_row(rec, theta_is_truth, r.law_status_names, row);
    s.append(row.data(), n);
  }
  return s;
}

void write_fault_report(const FaultReport& report, const std::filesystem::path& file,
                        bool theta_is_truth) {
  const std::string text = format_fault_report(report, theta_is_truth);
  std::FILE* f = std::fopen(file.c_str(), "w");
  if (f == nullptr) {
    const int err = errno;
    throw std::runtime_error("fault report: cannot open '" + file.string() +
                             "' for writing: " + std::strerror(err));
  }
  const bool wrote = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  const int write_err = errno;
  const bool closed = std::fclose(f) == 0;
  const int close_err = errno;
  if (!wrote || !closed) {
    // A report cut short (a full disk) would read as a report of nothing: none is clearer, and
    // the log and the exit say what the fault was.
    (void)std::remove(file.c_str());
    throw std::runtime_error("fault report: writing '" + file.string() +
                             "' failed: " + std::strerror(!wrote ? write_err : close_err));
  }
}

}  // namespace flexctl::runtime
