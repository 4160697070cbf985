#include "flexctl/runtime/telemetry.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "flexctl/version.hpp"
#include "support/file_size_limit.hpp"
#include "telemetry_util.hpp"

namespace flexctl::runtime {
namespace {

using test::read_csv;

std::filesystem::path temp_file(const std::string& name) {
  const auto dir = std::filesystem::path(::testing::TempDir()) / "flexctl_telemetry_test";
  std::filesystem::create_directories(dir);
  return dir / name;
}

CycleRecord record(std::uint64_t k) {
  CycleRecord r;
  r.sample = k;
  r.t_s = static_cast<double>(k) * 0.01;
  r.y = {0.001 * static_cast<double>(k), -0.5};
  r.u_applied = {1.5, -20.0};
  r.u_cmd = {1.5, -20.0};
  r.theta_meas_deg = 0.25;
  r.state = SupervisorState::kArmed;
  r.controlled = true;
  return r;
}

TEST(TelemetryTest, NRecordsInNRowsOutInOrderWithoutGaps) {
  constexpr std::uint64_t kN = 20000;  // more than one writer poll's worth, fewer than the ring
  const auto file = temp_file("in_order.csv");
  TelemetryInfo info;
  info.title = "flexctl run MP (test)";
  info.config_summary = "loop.period_ms: 10\nsupervisor.theta_limit_deg: 120";
  {
    TelemetryWriter w(file, config::TelemetryParams{}, info);
    for (std::uint64_t k = 0; k < kN; ++k) ASSERT_TRUE(w.try_push(record(k)));
    w.close();
    EXPECT_EQ(w.stats().pushed, kN);
    EXPECT_EQ(w.stats().dropped, 0u);
    EXPECT_EQ(w.stats().written, kN);
  }
  const test::Csv csv = read_csv(file);
  ASSERT_EQ(csv.rows.size(), kN);
  for (std::uint64_t k = 0; k < kN; ++k) {
    ASSERT_EQ(csv.rows[k].size(), csv.header.size()) << k;
    ASSERT_EQ(std::stoull(csv.rows[k][0]), k);
  }
  EXPECT_EQ(csv.header[0], "sample");
  const std::vector<std::string> design_columns = {
      "sample", "t_s", "theta_deg", "tip_mm", "v_theta_v", "v_oc_v", "v_m_v", "v_p_v", "status"};
  for (std::size_t i = 0; i < design_columns.size(); ++i)
    EXPECT_EQ(csv.header[i], design_columns[i]);
  EXPECT_EQ(csv.rows[3][csv.column("t_s")], "0.03");
  EXPECT_EQ(csv.rows[3][csv.column("v_theta_v")], "0.003");
  EXPECT_EQ(csv.rows[3][csv.column("tip_mm")], "nan");  // no truth on hardware
  EXPECT_EQ(csv.rows[3][csv.column("status")], "armed");
  EXPECT_EQ(csv.rows[3][csv.column("v_p_v")], "-20");
  EXPECT_EQ(csv.comment_value("# version:"),
            std::string(" ") + kVersion + ", git_revision: " + kGitRevision);
  EXPECT_EQ(csv.comments.front(), "# flexctl run MP (test)");
  EXPECT_FALSE(csv.comment_value("# start_time:").empty());
  EXPECT_FALSE(csv.comment_value("# units:").empty());
  EXPECT_TRUE(csv.has_comment("# config: loop.period_ms: 10"));
  EXPECT_TRUE(csv.has_comment("# config: supervisor.theta_limit_deg: 120"));
  EXPECT_EQ(csv.trailer, "# dropped 0 records");
}

// A sink downstream of the writer gets every record the writer took from the ring, in sample
// order, on the writer's thread (not the pushing one).
TEST(TelemetryTest, ADownstreamSinkGetsEveryRecordInOrderOffThePushingThread) {
  class Collect final : public RecordSink {
   public:
    void push(const CycleRecord& rec) noexcept override {
      samples.push_back(rec.sample);
      off_thread = off_thread && std::this_thread::get_id() != pusher;
    }
    std::vector<std::uint64_t> samples;
    std::thread::id pusher = std::this_thread::get_id();
    bool off_thread = true;
  } collect;
  collect.samples.reserve(5000);
  constexpr std::uint64_t kN = 5000;
  TelemetryWriter w(temp_file("downstream.csv"), config::TelemetryParams{}, TelemetryInfo{}, true,
                    &collect);
  RecordSink& as_sink = w;  // the cycle sees the writer through the interface
  for (std::uint64_t k = 0; k < kN; ++k) as_sink.push(record(k));
  w.close();
  ASSERT_EQ(collect.samples.size(), kN);
  for (std::uint64_t k = 0; k < kN; ++k) ASSERT_EQ(collect.samples[k], k);
  EXPECT_TRUE(collect.off_thread);
  EXPECT_EQ(w.stats().written, kN);
}

TEST(TelemetryTest, FullRingCountsDropsAndTheTrailerReportsThem) {
  const auto file = temp_file("drops.csv");
  config::TelemetryParams tiny;
  tiny.ring_capacity = 4;
  constexpr std::uint64_t kPushed = 100;
  std::uint64_t accepted = 0;
  {
    // A writer that has not started yet is a stalled consumer: the ring fills and stays full.
    TelemetryWriter w(file, tiny, TelemetryInfo{}, /*start_writer=*/false);
    ASSERT_GE(w.capacity(), 4u);
    for (std::uint64_t k = 0; k < kPushed; ++k) {
      if (w.try_push(record(k))) ++accepted;
    }
    EXPECT_EQ(accepted, w.capacity());
    EXPECT_EQ(w.stats().dropped, kPushed - accepted);
    w.start();
    w.close();
    EXPECT_EQ(w.stats().written, accepted);
  }
  const test::Csv csv = read_csv(file);
  ASSERT_EQ(csv.rows.size(), accepted);
  for (std::uint64_t k = 0; k < accepted; ++k) EXPECT_EQ(std::stoull(csv.rows[k][0]), k);
  EXPECT_EQ(csv.trailer, "# dropped " + std::to_string(kPushed - accepted) + " records");
}

TEST(TelemetryTest, DestructorFlushesAndClosesWithTrailer) {
  const auto file = temp_file("raii.csv");
  {
    TelemetryWriter w(file, config::TelemetryParams{}, TelemetryInfo{});
    for (std::uint64_t k = 0; k < 10; ++k) ASSERT_TRUE(w.try_push(record(k)));
  }  // no close(): RAII
  const test::Csv csv = read_csv(file);
  EXPECT_EQ(csv.rows.size(), 10u);
  EXPECT_EQ(csv.trailer, "# dropped 0 records");
}

TEST(TelemetryTest, UnwritableFileThrowsNamingThePath) {
  try {
    TelemetryWriter w("/nonexistent-dir/x.csv", config::TelemetryParams{}, TelemetryInfo{});
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("'/nonexistent-dir/x.csv'"), std::string::npos)
        << e.what();
  }
  config::TelemetryParams zero;
  zero.ring_capacity = 0;
  EXPECT_THROW(TelemetryWriter(temp_file("zero.csv"), zero, TelemetryInfo{}),
               std::invalid_argument);
}

TEST(TelemetryTest, FullDiskIsReportedByClose) {
  if (!std::filesystem::exists("/dev/full")) GTEST_FAIL() << "/dev/full is missing";
  TelemetryWriter w("/dev/full", config::TelemetryParams{}, TelemetryInfo{});
  for (std::uint64_t k = 0; k < 10; ++k) ASSERT_TRUE(w.try_push(record(k)));
  try {
    w.close();
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("No space left on device"), std::string::npos) << e.what();
  }
}

// The file stops growing in mid-run (a disk that fills up): the writer cuts the file back to
// its last whole row, writes nothing more and says why, so that what is kept is all valid.
TEST(TelemetryTest, AFileThatCannotGrowEndsOnItsLastWholeRow) {
  const auto file = temp_file("limited.csv");
  // Far below the 64 KiB buffer, so a buffer is cut short in the middle of a row.
  constexpr std::uint64_t kLimitBytes = 24 * 1024;
  constexpr std::uint64_t kBatch = 40;
  // Guard against a writer that never drains in a broken build; not a timing assertion.
  constexpr auto kHangGuard = std::chrono::seconds(20);
  std::uint64_t pushed = 0;
  std::string error;
  int write_error = 0;
  TelemetryStats stats;
  {
    const flexctl::test::FileSizeLimit limit(kLimitBytes);
    TelemetryWriter w(file, config::TelemetryParams{}, TelemetryInfo{});
    const auto give_up = std::chrono::steady_clock::now() + kHangGuard;
    while (w.write_error() == 0 && std::chrono::steady_clock::now() < give_up) {
      for (std::uint64_t k = 0; k < kBatch; ++k) ASSERT_TRUE(w.try_push(record(pushed++)));
      while (w.stats().written < pushed && w.write_error() == 0 &&
             std::chrono::steady_clock::now() < give_up) {
        std::this_thread::yield();
      }
    }
    write_error = w.write_error();
    try {
      w.close();
    } catch (const std::runtime_error& e) {
      error = e.what();
    }
    stats = w.stats();
  }
  EXPECT_EQ(write_error, EFBIG);
  EXPECT_NE(error.find("File too large"), std::string::npos) << error;
  EXPECT_LE(std::filesystem::file_size(file), kLimitBytes);

  std::ifstream in(file, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n') << "the file ends inside a row";
  const test::Csv csv = read_csv(file);
  ASSERT_GT(csv.rows.size(), 0u);
  EXPECT_EQ(csv.rows.size(), stats.written);
  EXPECT_LT(stats.written, pushed);
  for (std::size_t k = 0; k < csv.rows.size(); ++k) {
    ASSERT_EQ(csv.rows[k].size(), csv.header.size()) << "row " << k;
    ASSERT_EQ(std::stoull(csv.rows[k][0]), k);
  }
  EXPECT_TRUE(csv.tail.empty()) << "nothing is written after the failure, not even a trailer";
}

// Law status names as a law gives them (static storage), the second one longer than any DMC
// status, for the widest row.
constexpr std::array<std::string_view, 2> kNames = {"unconstrained",
                                                    "a_law_status_name_longer_than_any"};

TEST(TelemetryTest, RowColumnsMatchTheHeaderAndThetaSourceIsSelectable) {
  CycleRecord r = record(3);
  r.truth.theta_deg = 44.5;
  r.theta_meas_deg = 44.25;
  r.truth.tip_mm = 1.25;
  r.fault = Fault::kAngleLimit;
  r.state = SupervisorState::kFault;
  r.controlled = false;
  r.wake_late_us = 12.5;
  std::array<char, kMaxCsvRowChars> buf{};
  const std::string truth(buf.data(), format_csv_row(r, true, kNames, buf));
  const std::string meas(buf.data(), format_csv_row(r, false, kNames, buf));
  EXPECT_EQ(truth.substr(0, 15), "3,0.03,44.5,1.2");
  EXPECT_EQ(meas.substr(0, 16), "3,0.03,44.25,1.2");
  const auto count = [](const std::string& s, char c) {
    return static_cast<std::size_t>(std::count(s.begin(), s.end(), c));
  };
  EXPECT_EQ(count(truth, ','), count(std::string(csv_header_row()), ','));
  EXPECT_NE(truth.find(",fault,"), std::string::npos);
  EXPECT_NE(truth.find(",none,"), std::string::npos);  // dmc_status when not controlled
  EXPECT_NE(truth.find(",angle_limit,"), std::string::npos);
  EXPECT_EQ(truth.back(), '\n');

  // The widest row fits: every number at full width, the longest names.
  CycleRecord wide;
  wide.sample = ~std::uint64_t{0};
  wide.t_s = wide.wake_late_us = wide.compute_us = -1.2345678901234e-300;
  wide.y = wide.u_cmd = wide.u_applied = {-1.2345678901234e-300, -1.2345678901234e-300};
  wide.theta_meas_deg = wide.truth.theta_deg = wide.truth.tip_mm = -1.2345678901234e-300;
  wide.fault = Fault::kQpIterationBurst;
  wide.controlled = true;
  wide.law_status = 1;  // the longest name of kNames
  wide.read_status = hal::IoStatus::kWriteError;
  wide.write_status = hal::IoStatus::kWriteError;
  const std::string w(buf.data(), format_csv_row(wide, true, kNames, buf));
  EXPECT_EQ(w.front(), '1');
  EXPECT_EQ(count(w, ','), count(std::string(csv_header_row()), ','));
}

}  // namespace
}  // namespace flexctl::runtime
