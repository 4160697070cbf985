// Constrained-DMC QP benchmarks: BM_QpDmcReplay/<moves>/<start> replays a closed-loop sequence
// of 1500 QPs (15 s at Ts = 10 ms: setpoint 0 -> 45 deg, -> 20 deg at 7 s, a 0.5 V load step on
// v_m at 11 s) built from the lab-rig's exact step models, centralised 2 x 2 DMC with P = 30 on
// both CVs and `moves` moves per MV (3: 6 variables, 10: 20 variables).
//
// QP per sample (variables: the moves of v_m then of v_p). Unconstrained, this sequence peaks at
// 3.3 V on v_m and 114 V on v_p with moves up to 0.08 V and 11 V per sample, so the lab-rig
// limits (24 V, 200 V) would never bind; the limits below do, at every setpoint and load step:
// - rate limits as bounds: |du_m| <= 0.05 V, |du_p| <= 3 V per sample;
// - amplitude limits as lower-triangular cumulative rows: |u(k-1) + sum du| <= 2.5 V / 60 V;
// - output-limit rows of the dynamic matrix (what soft limits constrain; hard here, the slack
//   variables of an exact penalty would add one variable per limit): V_theta <= 1.05 x the
//   45 deg setpoint at k = 5, 15, 30 and |vibration| <= 9 V at k = 3, 8, 15.
// The sequence is generated once (plant = superposed exact step responses, DMC bias correction,
// the QP solution's first moves applied; fallback the clipped unconstrained move), then each
// benchmark iteration replays it through one solver, warm ("warm"), with warm starts off
// ("cold"), or two-tier as the controller runs it ("two_tier": the unconstrained move when it
// satisfies every limit, else the warm-started solve).
//
// Time: the framework's CPU time per item is the mean solve time over plain replays. Counters,
// from an untimed pass that solves every sample 5 times from the same solver state and keeps the
// fastest (robust to preemption on a shared machine, clock overhead subtracted): mean_us and
// worst_us per sample, mean_iter and max_iter, and the samples of one replay that ended
// constrained (non-empty active set), at the iteration cap or infeasible.

#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "bench_clock.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/qp.hpp"

namespace {

using flexctl::mpc::QpResult;
using flexctl::mpc::QpSolver;
using flexctl::mpc::QpStatus;

constexpr int kSamples = 1500;
constexpr int kP = 30;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kRate[2] = {0.05, 3.0};       // [V per sample]
constexpr double kAmplitude[2] = {2.5, 60.0};  // [V]
constexpr double kVibrationLimitV = 9.0;
constexpr int kThetaRows[] = {5, 15, 30};
constexpr int kVibrationRows[] = {3, 8, 15};
constexpr int kRows = 3 + 3;

struct Sample {
  Eigen::VectorXd g, l, u;
};

struct Sequence {
  Eigen::MatrixXd H, A;
  Eigen::VectorXd lb, ub;
  std::vector<Sample> samples;
  int constrained = 0;  // samples whose unconstrained move violated a limit when generated
};

Sequence make_sequence(int nu) {
  flexctl::config::LoadRequest req;
  req.preset = "lab-rig";
  const flexctl::config::Config cfg = flexctl::config::load(req);
  const flexctl::hal::BeamModel plant(cfg.plant);
  const double ts = flexctl::app::period_s(cfg);
  const flexctl::mpc::PlantStepModels models =
      flexctl::app::exact_step_models(plant, ts, flexctl::app::model_length_samples(cfg));
  const double sp45 = flexctl::app::theta_setpoint_v(cfg);  // V_theta at 45 deg
  const auto& pair = models.pair;
  const int n = 2 * nu;

  // Condensed DMC: D (2P x n) by CV rows, MV columns; H = 2 (D' D + R), R = rho sum a^2 (paper).
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(2 * kP, n);
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      D.block(cv * kP, mv * nu, kP, nu) = flexctl::mpc::build_dynamic_matrix(
          pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)], kP, nu);
    }
  }
  Eigen::VectorXd r(n);
  for (int mv = 0; mv < 2; ++mv) {
    double s = 0.0;
    for (int k = 1; k <= kP; ++k) {
      const double a = pair[static_cast<std::size_t>(mv)][static_cast<std::size_t>(mv)].a(k);
      s += a * a;
    }
    r.segment(mv * nu, nu).setConstant(0.1 * s);
  }
  Sequence seq;
  seq.H = 2.0 * (D.transpose() * D);
  seq.H.diagonal() += 2.0 * r;
  seq.A = Eigen::MatrixXd::Zero(2 * nu + kRows, n);
  for (int mv = 0; mv < 2; ++mv) {
    for (int k = 0; k < nu; ++k) seq.A.row(mv * nu + k).segment(mv * nu, k + 1).setOnes();
  }
  for (int i = 0; i < 3; ++i) seq.A.row(2 * nu + i) = D.row(kThetaRows[i] - 1);
  for (int i = 0; i < 3; ++i) seq.A.row(2 * nu + 3 + i) = D.row(kP + kVibrationRows[i] - 1);
  seq.lb.resize(n);
  seq.ub.resize(n);
  for (int mv = 0; mv < 2; ++mv) {
    seq.lb.segment(mv * nu, nu).setConstant(-kRate[mv]);
    seq.ub.segment(mv * nu, nu).setConstant(kRate[mv]);
  }

  // Outputs on absolute time 0..kSamples+P: the controller's prediction from its own moves and
  // the plant's, which also sees the load (an input disturbance the model does not know).
  const int len = kSamples + kP + 2;
  Eigen::MatrixXd yhat = Eigen::MatrixXd::Zero(len, 2), y = Eigen::MatrixXd::Zero(len, 2);
  auto apply = [&](Eigen::MatrixXd& out, int t, int mv, double du) {
    for (int cv = 0; cv < 2; ++cv) {
      const auto& m = pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      for (int tau = t + 1; tau < len; ++tau) out(tau, cv) += m.a(tau - t) * du;
    }
  };
  const double alpha[2] = {flexctl::mpc::pdt_alpha(ts, 2.5), 0.0};
  QpSolver qp(seq.H, seq.A);
  double u_prev[2] = {0.0, 0.0};
  Eigen::VectorXd e(2 * kP), x_unc(n);
  for (int t = 0; t < kSamples; ++t) {
    const double sp[2] = {t < 700 ? sp45 : sp45 * 20.0 / 45.0, 0.0};
    if (t == 1100) apply(y, t - 1, 0, 0.5);
    Sample s;
    s.l.resize(seq.A.rows());
    s.u.resize(seq.A.rows());
    double f[2][kP + 1];
    for (int cv = 0; cv < 2; ++cv) {
      const double bias = y(t, cv) - yhat(t, cv);
      for (int k = 1; k <= kP; ++k) {
        f[cv][k] = yhat(t + k, cv) + bias;
        const double ak = std::pow(alpha[cv], k);
        e(cv * kP + k - 1) = ak * y(t, cv) + (1.0 - ak) * sp[cv] - f[cv][k];
      }
    }
    s.g = -2.0 * D.transpose() * e;
    for (int mv = 0; mv < 2; ++mv) {
      s.l.segment(mv * nu, nu).setConstant(-kAmplitude[mv] - u_prev[mv]);
      s.u.segment(mv * nu, nu).setConstant(kAmplitude[mv] - u_prev[mv]);
    }
    for (int i = 0; i < 3; ++i) {
      s.l(2 * nu + i) = -kInf;
      s.u(2 * nu + i) = 1.05 * sp45 - f[0][kThetaRows[i]];
      s.l(2 * nu + 3 + i) = -kVibrationLimitV - f[1][kVibrationRows[i]];
      s.u(2 * nu + 3 + i) = kVibrationLimitV - f[1][kVibrationRows[i]];
    }
    qp.unconstrained(s.g, x_unc);
    Eigen::VectorXd du = x_unc;
    if (!qp.satisfies(x_unc, seq.lb, seq.ub, s.l, s.u)) {
      ++seq.constrained;
      if (qp.solve(s.g, seq.lb, seq.ub, s.l, s.u).status == QpStatus::kSolved) {
        du = qp.x();
      } else {
        // The fallback: the unconstrained first moves clipped to rate and amplitude.
        for (int mv = 0; mv < 2; ++mv) {
          double& d = du(mv * nu);
          d = std::clamp(d, -kRate[mv], kRate[mv]);
          d = std::clamp(u_prev[mv] + d, -kAmplitude[mv], kAmplitude[mv]) - u_prev[mv];
        }
      }
    }
    for (int mv = 0; mv < 2; ++mv) {
      const double d = du(mv * nu);
      u_prev[mv] += d;
      apply(yhat, t, mv, d);
      apply(y, t, mv, d);
    }
    seq.samples.push_back(std::move(s));
  }
  return seq;
}

const Sequence& sequence(int nu) {
  static std::map<int, Sequence> cache;
  auto it = cache.find(nu);
  if (it == cache.end()) it = cache.emplace(nu, make_sequence(nu)).first;
  return it->second;
}

enum class Start { kWarm, kCold, kTwoTier };

/// One sample as the controller runs it; returns the iterations (0 when the two-tier check
/// skipped the solve) and counts the outcome.
struct Outcome {
  int iterations = 0;
  QpStatus status = QpStatus::kSolved;
  bool constrained = false;
};
Outcome run_sample(QpSolver& qp, const Sequence& seq, const Sample& s, Start start,
                   Eigen::VectorXd& x_unc) {
  Outcome o;
  if (start == Start::kTwoTier) {
    qp.unconstrained(s.g, x_unc);
    if (qp.satisfies(x_unc, seq.lb, seq.ub, s.l, s.u)) return o;
  }
  const QpResult r = qp.solve(s.g, seq.lb, seq.ub, s.l, s.u);
  o.iterations = r.iterations;
  o.status = r.status;
  o.constrained = !qp.active_set().empty();
  return o;
}

void qp_replay(benchmark::State& state, int nu, Start start) {
  const Sequence& seq = sequence(nu);
  flexctl::mpc::QpSettings settings;
  settings.warm_start = start != Start::kCold;
  QpSolver qp(seq.H, seq.A, settings);
  Eigen::VectorXd x_unc(seq.H.rows());
  // Timed: plain replays; the framework's CPU time per item is the mean solve time.
  for (auto _ : state) {
    qp.reset();
    for (const Sample& s : seq.samples) {
      benchmark::DoNotOptimize(run_sample(qp, seq, s, start, x_unc));
      benchmark::DoNotOptimize(qp.x().data());
    }
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(seq.samples.size()));

  // Untimed profile pass: each sample is solved kRepeats times from the same solver state (a
  // copy) and the fastest time kept, so a preemption of this shared machine does not pass for
  // a slow solve; the clock-read overhead is measured the same way and subtracted.
  constexpr int kRepeats = 5;
  using flexctl::bench::Clock;
  const double overhead_s = flexctl::bench::clock_overhead_s();
  qp.reset();
  QpSolver trial = qp;
  double total_s = 0.0, worst_s = 0.0;
  long total_iterations = 0;
  int max_iterations = 0, limit = 0, infeasible = 0, constrained = 0;
  for (const Sample& s : seq.samples) {
    double best = 1.0;
    for (int rep = 0; rep < kRepeats; ++rep) {
      trial = qp;  // same sizes: copies without allocating
      const auto t0 = Clock::now();
      benchmark::DoNotOptimize(run_sample(trial, seq, s, start, x_unc));
      const auto t1 = Clock::now();
      best = std::min(best, std::chrono::duration<double>(t1 - t0).count() - overhead_s);
    }
    const Outcome o = run_sample(qp, seq, s, start, x_unc);
    total_s += best;
    worst_s = std::max(worst_s, best);
    total_iterations += o.iterations;
    max_iterations = std::max(max_iterations, o.iterations);
    limit += o.status == QpStatus::kIterationLimit ? 1 : 0;
    infeasible += o.status == QpStatus::kInfeasible ? 1 : 0;
    constrained += o.constrained ? 1 : 0;
  }
  const auto samples = static_cast<double>(seq.samples.size());
  state.counters["mean_us"] = 1e6 * total_s / samples;
  state.counters["worst_us"] = 1e6 * worst_s;
  state.counters["mean_iter"] = static_cast<double>(total_iterations) / samples;
  state.counters["max_iter"] = max_iterations;
  state.counters["constrained"] = constrained;
  state.counters["iter_limit"] = limit;
  state.counters["infeasible"] = infeasible;
}

const bool kRegistered = [] {
  const std::pair<const char*, Start> starts[] = {
      {"warm", Start::kWarm}, {"cold", Start::kCold}, {"two_tier", Start::kTwoTier}};
  for (const int nu : {3, 10}) {
    for (const auto& [name, start] : starts) {
      benchmark::RegisterBenchmark(("BM_QpDmcReplay/" + std::to_string(nu) + "/" + name).c_str(),
                                   qp_replay, nu, start)
          ->Unit(benchmark::kMicrosecond);
    }
  }
  return true;
}();

}  // namespace
