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
      Eigen::VectorXd sigma(kLength);
      for (int k = 0; k < kLength; ++k) {
        const double t = (k + 1) * m.ts_s;
        a(k) = cv == 0 && mv == 0
                   ? 2.5e-4 * (k + 1) - 5e-3 * (1.0 - std::exp(-t / 0.2))
                   : (cv + 1) * 1e-3 * (mv + 1) * (1.0 - std::exp(-t / 0.3)) * std::cos(6.0 * t);
        a(k) += g(rng);  // full-precision values, as an identification gives
        sigma(k) = 1e-6 * (1.0 + 0.01 * k) + std::abs(g(rng));
      }
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      m.pair[ucv][umv] = mpc::StepModel(a, cv == 0 && mv == 0);
      // One pair without a noise estimate: the file says so by leaving sigma out.
      if (cv + mv > 0) m.coefficient_sigma[ucv][umv] = sigma;
    }
  }
  return m;
}

Config sample_config() {
  LoadRequest req;
  req.overrides = {R"(rig_name="lab \"rig\" \\ 2")", "identification.repeats=4",
                   "identification.prbs=true", "identification.motor_pulse_s=0.25"};
  return load(req);
}

ModelMetadata sample_metadata() {
  ModelMetadata md;
  md.provenance = provenance_of(sample_config());
  md.date = "2025-03-01T12:00:00Z";
  md.git_revision = "0123456789ab";
  md.samples = 39300;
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
  ASSERT_EQ(f.metadata.provenance.size(), md.provenance.size());
  for (std::size_t i = 0; i < md.provenance.size(); ++i) {
    EXPECT_EQ(f.metadata.provenance[i].key, md.provenance[i].key);
    EXPECT_EQ(f.metadata.provenance[i].value, md.provenance[i].value) << md.provenance[i].key;
  }
  EXPECT_TRUE(compare_provenance(f.metadata.provenance, sample_config()).empty());
  EXPECT_EQ(f.metadata.date, md.date);
  EXPECT_EQ(f.metadata.git_revision, md.git_revision);
  EXPECT_EQ(f.metadata.samples, md.samples);
  EXPECT_EQ(f.metadata.noise_v, md.noise_v);
  EXPECT_EQ(f.metadata.fit_quality, md.fit_quality);
  EXPECT_EQ(f.metadata.suggested_horizon, md.suggested_horizon);
  EXPECT_TRUE(f.models.identified);
  // sigma to its three significant digits, and absent where it was not given.
  constexpr double kSigmaRounding = 5e-3;  // half a unit in the third significant digit
  EXPECT_EQ(f.models.coefficient_sigma[0][0].size(), 0);
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      if (cv + mv == 0) continue;
      const Eigen::VectorXd& want = in.coefficient_sigma[static_cast<std::size_t>(cv)]
                                                        [static_cast<std::size_t>(mv)];
      const Eigen::VectorXd& got = f.models.coefficient_sigma[static_cast<std::size_t>(cv)]
                                                             [static_cast<std::size_t>(mv)];
      ASSERT_EQ(got.size(), kLength);
      EXPECT_LE(((got - want).array() / want.array()).abs().maxCoeff(), kSigmaRounding);
    }
  }
  EXPECT_NE(text_.find("schema_version: 2"), std::string::npos);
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
  EXPECT_EQ(error_for(replaced("git_revision: \"0123", "git_revision: \"9123")), "");
}

TEST_F(ModelFileTest, ProvenanceIsCoveredByTheChecksumAndReadAsTheConfigurationReadsIt) {
  std::string m = error_for(replaced("rig_name: \"lab", "rig_name: \"our lab"));
  EXPECT_NE(m.find("checksum mismatch"), std::string::npos) << m;
  m = error_for(replaced("  plant.strain_gauge.amplifier_gain: 2000\n",
                         "  plant.strain_gauge.amplifier_gain: -5\n"));
  EXPECT_NE(m.find("provenance.plant.strain_gauge.amplifier_gain (-5) must be > 0"),
            std::string::npos)
      << m;
  m = error_for(replaced("  daq.backend: sim\n", "  daq.backend: sim\n  plant.modes: 4\n"));
  EXPECT_NE(m.find("unknown key provenance.plant.modes"), std::string::npos) << m;
  m = error_for(replaced("  plant.potentiometer.gain_v_per_rad: 0.3979\n", ""));
  EXPECT_NE(m.find("missing key provenance.plant.potentiometer.gain_v_per_rad"), std::string::npos)
      << m;
  m = error_for(replaced("\nprovenance:\n", "\nprovenancex:\n"));
  EXPECT_NE(m.find("unknown key provenancex"), std::string::npos) << m;
}

TEST(Provenance, ComparesWhatTheModelsMeanAndWhatIsOnlyForTheRecord) {
  LoadRequest lab;
  const Config rig = load(lab);
  const std::vector<ProvenanceEntry> recorded = provenance_of(rig);
  EXPECT_TRUE(compare_provenance(recorded, rig).empty());

  LoadRequest other;
  other.overrides = {"amplifiers.pzt.gain_v_per_v=15", "daq.strain_in.min_v=-5",
                     "daq.strain_in.max_v=5", "rig_name=\"rig 2\"", "amplifiers.pzt.limit_v=150",
                     "identification.repeats=5"};
  const std::vector<ProvenanceMismatch> d = compare_provenance(recorded, load(other));
  std::vector<std::string> meaning, record;
  for (const ProvenanceMismatch& x : d) {
    (x.effect == ProvenanceEffect::kMeaning ? meaning : record).push_back(x.key);
    if (x.key == "amplifiers.pzt.gain_v_per_v") {
      EXPECT_EQ(x.recorded, "20");
      EXPECT_EQ(x.configured, "15");
    }
  }
  EXPECT_EQ(meaning, (std::vector<std::string>{"amplifiers.pzt.gain_v_per_v", "daq.strain_in.min_v",
                                               "daq.strain_in.max_v"}));
  EXPECT_EQ(record, (std::vector<std::string>{"rig_name", "amplifiers.pzt.limit_v",
                                              "identification.repeats"}));

  // Another sensor: only the sensor is named, not the keys of two different gain chains.
  LoadRequest paper;
  paper.preset = "paper-simulation";
  const std::vector<ProvenanceMismatch> s = compare_provenance(provenance_of(load(paper)), rig);
  bool sensor = false;
  for (const ProvenanceMismatch& x : s) {
    EXPECT_EQ(x.key.find("plant.pvdf."), std::string::npos) << x.key;
    EXPECT_EQ(x.key.find("plant.strain_gauge."), std::string::npos) << x.key;
    if (x.key == "plant.vibration_sensor") {
      sensor = true;
      EXPECT_EQ(x.recorded, "pvdf");
      EXPECT_EQ(x.configured, "strain_gauge");
      EXPECT_EQ(x.effect, ProvenanceEffect::kMeaning);
    }
  }
  EXPECT_TRUE(sensor);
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
  // The first coefficient of vibration_pzt, changed in its tenth significant digit (the last
  // of 17 printed digits may be below the double's resolution and read back to the same value).
  const auto pair_at = text_.find("\nvibration_pzt:\n");
  const auto list_at = text_.find("[\n    ", pair_at) + 6;
  const auto end_at = text_.find(',', list_at);
  std::string t = text_;
  std::string number = t.substr(list_at, end_at - list_at);
  std::size_t digit = number.find_first_of("123456789");
  for (int d = 0; d < 9; ++d) digit = number.find_first_of("0123456789", digit + 1);
  ASSERT_NE(digit, std::string::npos) << number;
  char& last = number[digit];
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
  std::string m = error_for(replaced("schema_version: 2", "schema_version: 3"));
  EXPECT_NE(m.find("schema_version 3 is not supported"), std::string::npos) << m;
  EXPECT_NE(m.find("damaged.yaml:8"), std::string::npos) << "line of the key: " << m;
  m = error_for(replaced("schema_version: 2", "schema_version: 1"));
  EXPECT_NE(m.find("schema_version 1 records neither the configuration"), std::string::npos) << m;
  EXPECT_NE(m.find("identify the model again"), std::string::npos) << m;
  m = error_for(replaced("schema_version: 2\n", ""));
  EXPECT_NE(m.find("missing key schema_version"), std::string::npos) << m;
  m = error_for(replaced("schema_version: 2", "schema_version: one"));
  EXPECT_NE(m.find("not an integer"), std::string::npos) << m;
}

TEST_F(ModelFileTest, SigmaMustBeOnePerCoefficientAndNotNegative) {
  const auto list = text_.find("[\n    ", text_.find("sigma:", text_.find("\nvibration_motor:\n"))) + 6;
  std::string t = text_;
  t.erase(list, text_.find(", ", list) + 2 - list);
  std::string m = error_for(t);
  EXPECT_NE(m.find("vibration_motor.sigma has 299 values; model_length is 300"), std::string::npos)
      << m;
  t = text_;
  t.insert(list, "-");
  m = error_for(t);
  EXPECT_NE(m.find("vibration_motor.sigma must be >= 0"), std::string::npos) << m;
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
  m = error_for(replaced("  daq.backend: sim", "  daq.backend: !!str sim"));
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
  // A model longer than any model file holds is refused on write.
  mpc::PlantStepModels huge;
  for (auto& row : huge.pair) {
    for (auto& p : row) {
      p = mpc::StepModel(Eigen::VectorXd::Constant(kMaxModelLength + 1, 1.0 / 3.0), false);
    }
  }
  try {
    write_model_file(path_, huge, sample_metadata());
    ADD_FAILURE() << "oversized model accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("at most 100000"), std::string::npos) << e.what();
  }
  EXPECT_THROW(check_model_length(kMaxModelLength + 1, "controller.model_length_s"), ConfigError);
  EXPECT_NO_THROW(check_model_length(kMaxModelLength, "controller.model_length_s"));
  // The previous file is untouched by the failed writes.
  EXPECT_NO_THROW((void)read_model_file(path_));
}

// The read limit follows the model a file declares: a 30 s model at 2 ms (15000 coefficients
// per pair, with sigma about 3 MB) reads, while padding a short model's file to that size does
// not.
TEST_F(ModelFileTest, ReadLimitScalesWithTheDeclaredModelLength) {
  constexpr int kLong = 15000;
  mpc::PlantStepModels m;
  m.ts_s = 0.002;
  std::mt19937 rng{7};
  std::normal_distribution<double> g(0.0, 1.0);
  for (std::size_t cv = 0; cv < 2; ++cv) {
    for (std::size_t mv = 0; mv < 2; ++mv) {
      Eigen::VectorXd a(kLong);
      for (Eigen::Index k = 0; k < kLong; ++k) a(k) = 1e-3 * g(rng);
      m.pair[cv][mv] = mpc::StepModel(a, false);
      m.coefficient_sigma[cv][mv] = Eigen::VectorXd::Constant(kLong, 1.2345e-5);
    }
  }
  const std::string big = (dir_ / "big.yaml").string();
  write_model_file(big, m, sample_metadata());
  EXPECT_GT(fs::file_size(big), std::uintmax_t{2} << 20);
  EXPECT_EQ(read_model_file(big).models.pair[1][1].length(), kLong);
  // The short model of the fixture, padded with a comment to the long one's size.
  std::string padded = text_;
  padded.insert(text_.find("\nend: true"), "\n#" + std::string(fs::file_size(big), 'x'));
  const std::string msg = error_for(padded);
  EXPECT_NE(msg.find("a flexctl model file of model_length 300 is at most"), std::string::npos)
      << msg.substr(0, 300);
}

}  // namespace
}  // namespace flexctl::config
