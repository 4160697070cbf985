// Predicted-profile benchmarks: the profile's share of one DMC sample (correction, the reads of
// the free response over P, commit of the move) on Nm = 3000 step models (30 s at Ts = 10 ms),
// for 1 pair (one SISO controller: V_oc <- v_p), 2 pairs (MC: theta, V_oc <- v_m) and 3 pairs
// (MP: both controllers). BM_ProfileCommit/ring_baseline is the former implementation (one axpy
// of Nm + 1 per pair per sample), kept here only so that the ratio is measured in the same run;
// BM_ProfileCommit/blocked is mpc::PredictedProfiles.
//
// Each benchmark times 10,000 consecutive samples one by one after 1,000 untimed ones, five times
// from reset, and reports per sample median_us, p999_us and worst_us of the first run (the
// real-time figures: no sample may do a burst), floor_worst_us, the worst over samples of each
// sample's fastest run (what the algorithm itself costs at worst, with interrupts and
// preemption stripped), and clock_us, the cost of the pair of clock reads every sample includes.
// On a shared machine run it under SCHED_FIFO (chrt -f 10) for meaningful worst cases.

#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <random>
#include <vector>

#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/profile.hpp"
#include "flexctl/mpc/step_model.hpp"
#include "mpc/test_models.hpp"

namespace {

using flexctl::mpc::CvSpec;
using flexctl::mpc::DmcModel;
using flexctl::mpc::MvSpec;
using flexctl::mpc::PredictedProfiles;
using flexctl::mpc::second_order;
using flexctl::mpc::StepModel;

constexpr Eigen::Index kModelLength = 3000;  // Nm: 30 s at Ts = 10 ms
constexpr int kWarmupSamples = 1000;
constexpr int kTimedSamples = 10000;

__attribute__((target_clones("avx2", "default"))) void baseline_axpy(double* __restrict y,
                                                                     const double* __restrict x,
                                                                     double alpha,
                                                                     std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) y[i] += alpha * x[i];
}

/// The ring + scalar bias implementation PredictedProfiles replaced, unchanged.
class RingProfiles {
 public:
  explicit RingProfiles(const DmcModel& model)
      : model_(&model),
        length_(model.model_length() + 1),
        profile_(Eigen::MatrixXd::Zero(model.model_length() + 1, model.n_cv())),
        bias_(Eigen::VectorXd::Zero(model.n_cv())),
        moves_sum_(Eigen::VectorXd::Zero(model.n_mv())) {}

  void reset(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept {
    head_ = 0;
    profile_.setZero();
    moves_sum_.setZero();
    bias_ = y;
  }

  void add_correction(int i, double d) noexcept { bias_(i) += d; }

  [[nodiscard]] double at(int i, Eigen::Index k) const noexcept {
    Eigen::Index r = head_ + k;
    if (r >= length_) r -= length_;
    return profile_(r, i) + bias_(i);
  }

  void commit(const Eigen::Ref<const Eigen::VectorXd>& du) noexcept {
    moves_sum_ += du;
    const auto first = static_cast<std::size_t>(length_ - head_);
    const auto second = static_cast<std::size_t>(head_);
    for (int i = 0; i < model_->n_cv(); ++i) {
      double* p = profile_.col(i).data();
      for (int j = 0; j < model_->n_mv(); ++j) {
        if (du(j) == 0.0) continue;
        const double* a = model_->padded(i, j).data();
        baseline_axpy(p + head_, a, du(j), first);
        baseline_axpy(p, a + first, du(j), second);
      }
      const Eigen::Index last = head_ == 0 ? length_ - 1 : head_ - 1;
      double tail = p[last];
      for (int j = 0; j < model_->n_mv(); ++j) tail += model_->slope(i, j) * moves_sum_(j);
      p[head_] = tail;
    }
    head_ = head_ + 1 == length_ ? 0 : head_ + 1;
  }

 private:
  const DmcModel* model_;
  Eigen::Index length_;
  Eigen::Index head_ = 0;
  Eigen::MatrixXd profile_;
  Eigen::VectorXd bias_;
  Eigen::VectorXd moves_sum_;
};

/// MP's two controllers with the paper's experiment horizons: [theta; V_oc] <- v_m (P = 30 / 15,
/// nu = 3, 2 pairs) and V_oc <- v_p (P = 15, nu = 2, 1 pair).
struct MpModels {
  DmcModel motor;
  DmcModel pzt;
};

MpModels mp_models() {
  CvSpec theta{.models = {second_order(0.02, 0.3, 0.9, kModelLength, true)},
               .prediction_horizon = 30};
  CvSpec voc_m{.models = {second_order(0.5, 0.12, 0.01, kModelLength, false)},
               .prediction_horizon = 15};
  CvSpec voc_p{.models = {second_order(0.8, 0.12, 0.01, kModelLength, false)},
               .prediction_horizon = 15};
  return MpModels{DmcModel({theta, voc_m}, {MvSpec{.move_horizon = 3, .lambda = 0.1}}),
                  DmcModel({voc_p}, {MvSpec{.move_horizon = 2, .lambda = 0.1}})};
}

/// One controller's profile work in a sample, as DmcController does it: d = y - yhat(t|t-1)
/// added to each CV, the reads of yhat(t + k) for k = 1..P into the error vector e (rows()),
/// and the commit of the move.
template <class Profiles>
void controller_sample(Profiles& prof, const DmcModel& model, double y, const Eigen::VectorXd& du,
                       Eigen::VectorXd& e) noexcept {
  for (int i = 0; i < model.n_cv(); ++i) {
    prof.add_correction(i, y - prof.at(i, 0));
    const Eigen::Index off = model.row_offset(i);
    for (int k = 1; k <= model.cv(i).prediction_horizon; ++k) e(off + k - 1) = y - prof.at(i, k);
  }
  benchmark::DoNotOptimize(e.data());
  benchmark::ClobberMemory();
  prof.commit(du);
}

template <class Profiles>
void BM_ProfileCommit(benchmark::State& state) {
  const auto pairs = static_cast<int>(state.range(0));
  const MpModels models = mp_models();
  std::vector<const DmcModel*> controllers;
  if (pairs == 1) controllers = {&models.pzt};
  if (pairs == 2) controllers = {&models.motor};
  if (pairs == 3) controllers = {&models.motor, &models.pzt};
  std::vector<Profiles> profiles;
  std::vector<Eigen::VectorXd> errors;
  for (const DmcModel* m : controllers) {
    profiles.emplace_back(*m);
    errors.emplace_back(Eigen::VectorXd::Zero(m->rows()));
  }

  // Inputs drawn at setup: small moves of either sign, every one non-zero (the baseline skips
  // zero moves), and measurements near the starting output.
  constexpr std::size_t kInputs = 4096;
  std::mt19937 rng{42};
  std::normal_distribution<double> n01;
  std::vector<Eigen::VectorXd> du(kInputs, Eigen::VectorXd::Zero(1));
  std::vector<double> y(kInputs);
  for (std::size_t s = 0; s < kInputs; ++s) {
    du[s](0) = 0.01 * (n01(rng) + (n01(rng) > 0.0 ? 0.1 : -0.1));
    y[s] = 1e-3 * n01(rng);
  }
  const auto sample = [&](std::size_t s) noexcept {
    const std::size_t in = s % kInputs;
    for (std::size_t c = 0; c < profiles.size(); ++c) {
      controller_sample(profiles[c], *controllers[c], y[in], du[in], errors[c]);
    }
  };

  // Every run starts from reset with the same inputs, so sample s does the same work in every
  // run: the minimum over runs strips interrupts and preemption, and its maximum over s is the
  // worst cost the algorithm itself has (a deferred burst would show there).
  constexpr int kRuns = 5;
  using Clock = std::chrono::steady_clock;
  std::vector<std::vector<double>> us(kRuns, std::vector<double>(kTimedSamples));
  std::vector<double> clock_us(kTimedSamples);
  for (auto _ : state) {
    for (int run = 0; run < kRuns; ++run) {
      for (std::size_t c = 0; c < profiles.size(); ++c) {
        profiles[c].reset(Eigen::VectorXd::Zero(controllers[c]->n_cv()));
      }
      for (int s = 0; s < kWarmupSamples; ++s) sample(static_cast<std::size_t>(s));
      std::vector<double>& t = us[static_cast<std::size_t>(run)];
      for (int s = 0; s < kTimedSamples; ++s) {
        const auto t0 = Clock::now();
        sample(static_cast<std::size_t>(kWarmupSamples + s));
        const auto t1 = Clock::now();
        t[static_cast<std::size_t>(s)] = std::chrono::duration<double, std::micro>(t1 - t0).count();
      }
    }
    for (double& t : clock_us) {
      const auto t0 = Clock::now();
      const auto t1 = Clock::now();
      t = std::chrono::duration<double, std::micro>(t1 - t0).count();
    }
    double total_us = 0.0;
    for (const double t : us.front()) total_us += t;
    state.SetIterationTime(1e-6 * total_us / kTimedSamples);
  }

  std::vector<double> floor_us(kTimedSamples);
  for (std::size_t s = 0; s < floor_us.size(); ++s) {
    floor_us[s] = us.front()[s];
    for (const std::vector<double>& run : us) floor_us[s] = std::min(floor_us[s], run[s]);
  }
  const auto quantile = [](std::vector<double> v, double q) {
    const auto n = static_cast<std::ptrdiff_t>(q * static_cast<double>(v.size() - 1));
    std::nth_element(v.begin(), v.begin() + n, v.end());
    return v[static_cast<std::size_t>(n)];
  };
  // The first run's 10,000 samples as the loop would see them, then the interference-free worst.
  state.counters["median_us"] = quantile(us.front(), 0.5);
  state.counters["p999_us"] = quantile(us.front(), 0.999);
  state.counters["worst_us"] = *std::max_element(us.front().begin(), us.front().end());
  state.counters["floor_worst_us"] = *std::max_element(floor_us.begin(), floor_us.end());
  state.counters["clock_us"] = quantile(clock_us, 0.5);
}

[[maybe_unused]] const bool kRegistered = [] {
  for (auto* b : {benchmark::RegisterBenchmark("BM_ProfileCommit/ring_baseline",
                                               BM_ProfileCommit<RingProfiles>),
                  benchmark::RegisterBenchmark("BM_ProfileCommit/blocked",
                                               BM_ProfileCommit<PredictedProfiles>)}) {
    // One iteration is one run of 10,000 samples; the reported time is the mean per sample.
    b->ArgName("pairs")->DenseRange(1, 3)->Iterations(1)->UseManualTime()->Unit(
        benchmark::kMicrosecond);
  }
  return true;
}();

}  // namespace
