// Model files: round trip, and every kind of damaged file refused with a message that names
// the file and the key or line.

#include "flexctl/config/model_file.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include "support/file_size_limit.hpp"

namespace flexctl::config {
namespace {

namespace fs = std::filesystem;

constexpr int kLength = 300;

mpc::PlantStepModels sample_models() {
  std::mt19937 rng{42};
  std::normal_distribution<double> g(0.0, 1e-6);
  mpc::PlantStepModels m;
  m.ts_s = 0.01;
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      Eigen::VectorXd a(kLength);
      for (int k = 0; k < kLength; ++k) {
        const double t = (k + 1) * m.ts_s;
        a(k) = cv == 0 && mv == 0
                   ? 2.5e-4 * (k + 1) - 5e-3 * (1.0 - std::exp(-t / 0.2))
                   : (cv + 1) * 1e-3 * (mv + 1) * (1.0 - std::exp(-t / 0.3)) * std::cos(6.0 * t);
        a(k) += g(rng);  // full-precision values, as an identification gives
      }
      m.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)] =
          mpc::StepModel(a, cv == 0 && mv == 0);
    }
  }
  return m;
}

ModelMetadata sample_metadata() {
  ModelMetadata md;
  md.rig_name = "lab \"rig\" \\ 2";
  md.date = "2025-03-01T12:00:00Z";
  md.git_revision = "0123456789ab";
  md.backend = "sim";
  md.samples = 39300;
  md.plan.repeats = 4;
  md.plan.prbs = true;
  md.plan.motor_pulse_s = 0.25;
  md.noise_v = {0.0005, 0.00051};
  md.fit_quality = {{{0.016, 0.66}, {0.026, 0.011}}};
  md.suggested_horizon = {{{77, 805}, {289, 347}}};
  return md;
}

class ModelFileTest : public ::testing::Test {
 protected:
  ModelFileTest()
      : dir_(fs::temp_directory_path() /
             ("flexctl_model_file_test_" + std::to_string(::getpid()) + "_" +
              ::testing::UnitTest::GetInstance()->current_test_info()->name())) {
    fs::create_directories(dir_);
    path_ = (dir_ / "model.yaml").string();
    write_model_file(path_, sample_models(), sample_metadata());
    std::ifstream in(path_);
    std::stringstream ss;
    ss << in.rdbuf();
    text_ = ss.str();
  }
  ~ModelFileTest() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  /// Writes `text` as a second file and returns the read error ("" if it was accepted).
  std::string error_for(const std::string& text) {
    const std::string p = (dir_ / "damaged.yaml").string();
    {
      std::ofstream out(p, std::ios::binary);
      out << text;
    }
    try {
      (void)read_model_file(p);
    } catch (const ConfigError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("damaged.yaml"), std::string::npos) << "message must name the file: " << m;
      return m;
    }
    return "";
  }

  /// text_ with the first occurrence of `from` replaced by `to`.
  std::string replaced(const std::string& from, const std::string& to) const {
    std::string t = text_;
    const auto at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) t.replace(at, from.size(), to);
    return t;
  }

  fs::path dir_;
  std::string path_;
  std::string text_;
};

TEST_F(ModelFileTest, RoundTripIsExact) {
  const mpc::PlantStepModels in = sample_models();
  const ModelFile f = read_model_file(path_);
  EXPECT_EQ(f.path, path_);
  EXPECT_EQ(f.models.ts_s, in.ts_s);
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto& a = in.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      const auto& b = f.models.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      EXPECT_EQ(b.integrating(), a.integrating());
      EXPECT_EQ(b.length(), kLength);
      // Bit-exact: the writer prints the shortest text that reads back to the same double.
      EXPECT_TRUE((a.coefficients().array() == b.coefficients().array()).all());
      EXPECT_EQ(b.slope(), a.slope());
    }
  }
  const ModelMetadata md = sample_metadata();
  EXPECT_EQ(f.metadata.rig_name, md.rig_name);
  EXPECT_EQ(f.metadata.date, md.date);
  EXPECT_EQ(f.metadata.git_revision, md.git_revision);
  EXPECT_EQ(f.metadata.backend, md.backend);
  EXPECT_EQ(f.metadata.samples, md.samples);
  EXPECT_EQ(f.metadata.plan.repeats, 4);
  EXPECT_TRUE(f.metadata.plan.prbs);
  EXPECT_EQ(f.metadata.plan.motor_pulse_s, 0.25);
  EXPECT_EQ(f.metadata.plan.pzt_amplitude_v, md.plan.pzt_amplitude_v);
  EXPECT_EQ(f.metadata.noise_v, md.noise_v);
  EXPECT_EQ(f.metadata.fit_quality, md.fit_quality);
  EXPECT_EQ(f.metadata.suggested_horizon, md.suggested_horizon);
  EXPECT_NE(text_.find("schema_version: 1"), std::string::npos);
  EXPECT_EQ(text_.substr(text_.size() - 10), "end: true\n");
  EXPECT_FALSE(fs::exists(path_ + ".tmp." + std::to_string(::getpid())));
}

TEST_F(ModelFileTest, TextEntryPointsAgreeWithTheFileOnes) {
  // The writer's text is the file's bytes, and the reader of a text is the reader of the file.
  EXPECT_EQ(format_model_file(sample_models(), sample_metadata(), path_), text_);
  const ModelFile from_file = read_model_file(path_);
  const ModelFile from_text = parse_model_file(text_, "named.yaml");
  EXPECT_EQ(from_text.path, "named.yaml");
  EXPECT_EQ(format_model_file(from_text.models, from_text.metadata, path_),
            format_model_file(from_file.models, from_file.metadata, path_));
  const std::string damaged = replaced("end: true", "end: false");
  const std::string file_error = error_for(damaged);
  try {
    (void)parse_model_file(damaged, (dir_ / "damaged.yaml").string());
    ADD_FAILURE() << "a damaged text was accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.what(), file_error);
  }
}

TEST_F(ModelFileTest, EmptyDateIsFilledInAndMetadataMayBeEdited) {
  ModelMetadata md = sample_metadata();
  md.date.clear();
  write_model_file(path_, sample_models(), md);
  EXPECT_EQ(read_model_file(path_).metadata.date.size(), 20u);  // 2025-03-01T12:00:00Z
  EXPECT_EQ(error_for(replaced("rig_name: \"lab", "rig_name: \"our lab")), "");
}

TEST_F(ModelFileTest, CheckCompatibleComparesTheSamplePeriod) {
  const ModelFile f = read_model_file(path_);
  EXPECT_NO_THROW(check_compatible(f, 0.01));
  EXPECT_NO_THROW(check_compatible(f, 10.0 / 1000.0));
  try {
    check_compatible(f, 0.005);
    ADD_FAILURE() << "a 5 ms loop must refuse a 10 ms model";
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(path_), std::string::npos) << m;
    EXPECT_NE(m.find("0.01"), std::string::npos) << m;
    EXPECT_NE(m.find("loop.period_ms is 5"), std::string::npos) << m;
  }
  EXPECT_THROW(check_compatible(f, 0.0), ConfigError);
}

TEST_F(ModelFileTest, TruncatedFilesAreRefused) {
  // Cut at every line boundary of the second half and inside numbers: never accepted.
  int tried = 0;
  for (std::size_t cut = text_.size() / 2; cut < text_.size() - 1; cut += 997) {
    const std::string m = error_for(text_.substr(0, cut));
    EXPECT_NE(m, "") << "accepted a file cut at byte " << cut;
    ++tried;
  }
  EXPECT_GT(tried, 5);
  const std::string m = error_for(text_.substr(0, text_.rfind("end: true")));
  EXPECT_NE(m.find("truncated"), std::string::npos) << m;
  EXPECT_NE(error_for("").find("truncated"), std::string::npos);
}

TEST_F(ModelFileTest, EditedNumbersFailTheChecksum) {
  // The first coefficient of vibration_pzt, changed in its last printed digit.
  const auto pair_at = text_.find("\nvibration_pzt:\n");
  const auto list_at = text_.find("[\n    ", pair_at) + 6;
  const auto end_at = text_.find(',', list_at);
  std::string t = text_;
  std::string number = t.substr(list_at, end_at - list_at);
  char& last = number[number.find_last_of("0123456789")];
  last = last == '9' ? '8' : static_cast<char>(last + 1);
  t.replace(list_at, end_at - list_at, number);
  const std::string m = error_for(t);
  EXPECT_NE(m.find("checksum mismatch"), std::string::npos) << m;
  EXPECT_NE(m.find("damaged.yaml:"), std::string::npos) << "the checksum line: " << m;

  EXPECT_NE(error_for(replaced("ts_s: 0.01", "ts_s: 0.02")).find("checksum"), std::string::npos);
  EXPECT_NE(error_for(replaced("checksum: \"fnv1a64:", "checksum: \"fnv1a64:0")).find("checksum"),
            std::string::npos);
}

TEST_F(ModelFileTest, MissingPairWrongCountAndNonFiniteAreRefusedWithTheKey) {
  // Missing pair: drop the whole theta_pzt section.
  const auto from = text_.find("\ntheta_pzt:\n") + 1;
  const auto to = text_.find("\nvibration_motor:\n") + 1;
  std::string t = text_;
  t.erase(from, to - from);
  std::string m = error_for(t);
  EXPECT_NE(m.find("missing key theta_pzt"), std::string::npos) << m;

  // One coefficient too few.
  const auto list = text_.find("[\n    ", text_.find("\nvibration_motor:\n")) + 6;
  t = text_;
  t.erase(list, text_.find(", ", list) + 2 - list);
  m = error_for(t);
  EXPECT_NE(m.find("vibration_motor.coefficients has 299 values; model_length is 300"),
            std::string::npos)
      << m;

  // Non-finite and non-numeric values.
  const auto first = text_.find("[\n    ", text_.find("\ntheta_motor:\n")) + 6;
  const auto comma = text_.find(',', first);
  for (const char* bad : {".nan", "-.inf", "inf", "nan"}) {
    t = text_;
    t.replace(first, comma - first, bad);
    m = error_for(t);
    EXPECT_NE(m.find("theta_motor.coefficients[1]"), std::string::npos) << m;
    EXPECT_NE(m.find("not finite"), std::string::npos) << m;
  }
  t = text_;
  t.replace(first, comma - first, "\"1e-3\"");
  EXPECT_NE(error_for(t).find("plain number"), std::string::npos);
  t = text_;
  t.replace(first, comma - first, "1e-3x");
  EXPECT_NE(error_for(t).find("not a number"), std::string::npos);
  t = text_;
  t.replace(first, comma - first, "1e999");
  EXPECT_NE(error_for(t).find("out of the range"), std::string::npos);
}

TEST_F(ModelFileTest, SchemaVersionIsChecked) {
  std::string m = error_for(replaced("schema_version: 1", "schema_version: 2"));
  EXPECT_NE(m.find("schema_version 2 is not supported"), std::string::npos) << m;
  EXPECT_NE(m.find("damaged.yaml:6"), std::string::npos) << "line of the key: " << m;
  m = error_for(replaced("schema_version: 1\n", ""));
  EXPECT_NE(m.find("missing key schema_version"), std::string::npos) << m;
  m = error_for(replaced("schema_version: 1", "schema_version: one"));
  EXPECT_NE(m.find("not an integer"), std::string::npos) << m;
}

TEST_F(ModelFileTest, SlopeMustMatchTheLastCoefficients) {
  const auto at = text_.find("slope: ", text_.find("\ntheta_motor:\n")) + 7;
  std::string t = text_;
  t.replace(at, text_.find('\n', at) - at, "0.5");
  std::string m = error_for(t);
  EXPECT_NE(m.find("theta_motor.slope (0.5) must be a_Nm - a_{Nm-1}"), std::string::npos) << m;
  const auto other = text_.find("slope: ", text_.find("\ntheta_pzt:\n")) + 7;
  t = text_;
  t.replace(other, text_.find('\n', other) - other, "1e-3");
  m = error_for(t);
  EXPECT_NE(m.find("theta_pzt.slope"), std::string::npos) << m;
}

TEST_F(ModelFileTest, GarbageIsRefusedWithoutCrashing) {
  EXPECT_NE(error_for(std::string("\x7f"
                                  "ELF\x02\x01\x01\0\0\0",
                                  10)),
            "");
  EXPECT_NE(error_for("[1, 2, 3]\n").find("mapping"), std::string::npos);
  EXPECT_NE(error_for("just a string\n"), "");
  EXPECT_NE(error_for("a: [1, 2\nend: true\n"), "");
  EXPECT_NE(error_for(std::string(200, '[')), "");
  std::string deep;
  for (int i = 0; i < 200; ++i) deep += std::string(static_cast<std::size_t>(i), ' ') + "k:\n";
  EXPECT_NE(error_for(deep).find("nesting"), std::string::npos);
  // Aliases (alias bombs) and tags are refused, even in metadata.
  std::string m = error_for(replaced("  rig_name: ", "  rig_name: &r "));
  EXPECT_NE(m.find("aliases"), std::string::npos) << m;
  m = error_for(replaced("  backend: \"sim\"", "  backend: !!str sim"));
  EXPECT_NE(m.find("tags"), std::string::npos) << m;
  m = error_for(replaced("model_length: 300\n", "model_length: 300\nmodel_length: 300\n"));
  EXPECT_NE(m.find("duplicate key model_length"), std::string::npos) << m;
  m = error_for(replaced("model_length: 300\n", "model_length: 300\nmodel_lenght: 300\n"));
  EXPECT_NE(m.find("unknown key model_lenght"), std::string::npos) << m;
  m = error_for(replaced("end: true", "end: false"));
  EXPECT_NE(m.find("end must be true"), std::string::npos) << m;
}

TEST_F(ModelFileTest, MissingFileAndDirectoryAreRefused) {
  EXPECT_THROW((void)read_model_file((dir_ / "nope.yaml").string()), ConfigError);
  EXPECT_THROW((void)read_model_file(dir_.string()), ConfigError);
  EXPECT_THROW((void)read_model_file(""), ConfigError);
}

// A disk that fills up while a new model is written (a file that cannot grow past a few KiB,
// far below the model's size): the write is refused naming why, and the model file already
// there is left whole, not half-overwritten, with no temporary file beside it.
TEST_F(ModelFileTest, AFullDiskLeavesTheOldModelFileWhole) {
  mpc::PlantStepModels changed = sample_models();
  changed.ts_s = 0.02;
  std::string error;
  {
    const flexctl::test::FileSizeLimit limit(4096);
    try {
      write_model_file(path_, changed, sample_metadata());
    } catch (const ConfigError& e) {
      error = e.what();
    }
  }
  EXPECT_NE(error.find("File too large"), std::string::npos) << error;
  std::ifstream in(path_);
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(ss.str(), text_);
  EXPECT_EQ(read_model_file(path_).models.ts_s, 0.01);
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename(), "model.yaml") << "left behind: " << e.path();
  }
}

TEST_F(ModelFileTest, WriterRefusesBadModelsAndUnwritablePaths) {
  mpc::PlantStepModels m = sample_models();
  m.pair[1][1] = mpc::StepModel(Eigen::VectorXd::Ones(kLength - 1), false);
  try {
    write_model_file(path_, m, sample_metadata());
    ADD_FAILURE() << "mixed lengths accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("vibration_pzt has 299 coefficients"), std::string::npos)
        << e.what();
  }
  m = sample_models();
  m.ts_s = 0.0;
  EXPECT_THROW(write_model_file(path_, m, sample_metadata()), ConfigError);
  EXPECT_THROW(write_model_file((dir_ / "no" / "such" / "dir.yaml").string(), sample_models(),
                                sample_metadata()),
               ConfigError);
  // A model longer than the reader takes is refused on write, not on the next read.
  mpc::PlantStepModels huge;
  for (auto& row : huge.pair) {
    for (auto& p : row) p = mpc::StepModel(Eigen::VectorXd::Constant(20000, 1.0 / 3.0), false);
  }
  try {
    write_model_file(path_, huge, sample_metadata());
    ADD_FAILURE() << "oversized model accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("model_length"), std::string::npos) << e.what();
  }
  // The previous file is untouched by the failed writes.
  EXPECT_NO_THROW((void)read_model_file(path_));
}

}  // namespace
}  // namespace flexctl::config
