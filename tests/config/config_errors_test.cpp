// Bad input of every kind must end in a ConfigError that says what is wrong and where: never a
// crash, a hang, an abort or another exception type.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "config_test_util.hpp"
#include "flexctl/config/config.hpp"
#include "presets.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config {
namespace {

using test::file_request;
using test::load_error;
using test::ScratchDir;
using test::set_request;
using ::testing::AllOf;
using ::testing::AnyOf;
using ::testing::HasSubstr;
using ::testing::Not;

// ---- the corpus of bad files -------------------------------------------------------------

const std::filesystem::path kBadDir =
    std::filesystem::path(FLEXCTL_SOURCE_DIR) / "tests" / "data" / "config" / "bad";

std::vector<std::string> bad_files() {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(kBadDir, ec)) {
    if (entry.path().extension() == ".yaml") names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

class BadConfigFile : public ::testing::TestWithParam<std::string> {};

// Each file's first line is `# expect: <fragment>`; `{file}` in the fragment is the file's path,
// so fragments pin the reported line as well as the wording.
TEST_P(BadConfigFile, FailsWithTheExpectedMessage) {
  const std::string path = (kBadDir / GetParam()).string();
  const std::string text = test::read_text(path);
  constexpr std::string_view kTag = "# expect: ";
  ASSERT_TRUE(text.starts_with(kTag)) << "first line must be `# expect: <fragment>`";
  std::string fragment = text.substr(kTag.size(), text.find('\n') - kTag.size());
  if (const std::size_t at = fragment.find("{file}"); at != std::string::npos) {
    fragment.replace(at, 6, path);
  }
  ASSERT_FALSE(fragment.empty());
  const std::string message = load_error(file_request(path));
  EXPECT_THAT(message, HasSubstr(fragment));
  EXPECT_THAT(message, HasSubstr(path + ":")) << "every message from a file names file:line";
}

INSTANTIATE_TEST_SUITE_P(Corpus, BadConfigFile, ::testing::ValuesIn(bad_files()),
                         [](const ::testing::TestParamInfo<std::string>& param) {
                           std::string name = param.param.substr(0, param.param.size() - 5);
                           std::replace(name.begin(), name.end(), '-', '_');
                           return name;
                         });

TEST(BadConfigCorpus, CoversEveryClassOfBadInput) {
  const std::vector<std::string> files = bad_files();
  for (const char* prefix : {"unknown-key", "wrong-type", "out-of-range", "non-finite", "missing",
                             "malformed", "duplicate", "alias", "deep", "binary", "cross-",
                             "bad-enum", "unknown-preset", "yaml-tag", "multiple-documents"}) {
    EXPECT_TRUE(std::any_of(files.begin(), files.end(), [&](const std::string& f) {
      return f.starts_with(prefix);
    })) << prefix;
  }
  constexpr std::size_t kMinCorpus = 70;
  EXPECT_GE(files.size(), kMinCorpus);
}

// ---- files that are not config files -----------------------------------------------------

TEST(ConfigFileErrors, MissingFile) {
  const ScratchDir dir;
  const std::string path = (dir.path() / "absent.yaml").string();
  EXPECT_THAT(load_error(file_request(path)),
              AllOf(HasSubstr("cannot read config file " + path), HasSubstr("No such file")));
}

TEST(ConfigFileErrors, Directory) {
  const ScratchDir dir;
  EXPECT_THAT(load_error(file_request(dir.path().string())),
              HasSubstr("config file " + dir.path().string() + " is a directory"));
}

TEST(ConfigFileErrors, CharacterDevice) {
  EXPECT_THAT(load_error(file_request("/dev/null")),
              HasSubstr("config file /dev/null is not a regular file"));
}

TEST(ConfigFileErrors, Fifo) {
  // Opening a FIFO without a writer would block: it must be refused before it is opened.
  const ScratchDir dir;
  const std::string path = (dir.path() / "fifo.yaml").string();
  ASSERT_EQ(::mkfifo(path.c_str(), 0600), 0);
  EXPECT_THAT(load_error(file_request(path)), HasSubstr("is not a regular file"));
}

TEST(ConfigFileErrors, HugeFileIsRefusedUnread) {
  const ScratchDir dir;
  const std::string path = dir.write("huge.yaml", std::string(detail::kMaxTextBytes + 1, '#'));
  EXPECT_THAT(load_error(file_request(path)),
              HasSubstr("is " + std::to_string(detail::kMaxTextBytes + 1) + " bytes; at most"));
}

TEST(ConfigFileErrors, LargeValidFileBelowTheLimitLoads) {
  const ScratchDir dir;
  std::string text;
  const std::string comment = "# " + std::string(97, 'c') + "\n";
  while (text.size() + comment.size() < detail::kMaxTextBytes - 64) text += comment;
  text += "plant:\n  modes: 5\n";
  EXPECT_EQ(load(file_request(dir.write("big.yaml", text))).plant.modes, 5);
}

TEST(ConfigFileErrors, UnreachableAndUnreadablePaths) {
  const ScratchDir dir;
  const std::string file = dir.write("rig.yaml", "plant:\n  modes: 4\n");
  EXPECT_THAT(load_error(file_request(file + "/child.yaml")),
              AllOf(HasSubstr("cannot read config file " + file + "/child.yaml"),
                    HasSubstr("Not a directory")));
  // Permission bits do not stop root, so the unreadable case only exists for other users.
  if (::geteuid() != 0) {
    ASSERT_EQ(::chmod(file.c_str(), 0), 0);
    EXPECT_THAT(load_error(file_request(file)), HasSubstr("cannot open config file " + file));
  }
}

// ---- hostile YAML built at run time --------------------------------------------------------

TEST(ConfigHostileYaml, HundredThousandOpenBrackets) {
  const ScratchDir dir;
  for (const char open : {'[', '{'}) {
    const std::string path = dir.write("deep.yaml", "plant: " + std::string(100000, open) + "\n");
    EXPECT_THAT(load_error(file_request(path)),
                AllOf(HasSubstr("nesting deeper than 64 levels"), HasSubstr(path + ":1")));
  }
}

TEST(ConfigHostileYaml, DeepBlockIndentation) {
  const ScratchDir dir;
  std::string text;
  for (int i = 0; i < 1000; ++i) text += std::string(static_cast<std::size_t>(i), ' ') + "k:\n";
  const std::string path = dir.write("indent.yaml", text);
  EXPECT_THAT(load_error(file_request(path)),
              AllOf(HasSubstr("nesting deeper than 64 levels"), HasSubstr(path + ":65")));
}

TEST(ConfigHostileYaml, DeepNestingHiddenFromThePreScanIsStillBounded) {
  // A quote the pre-scan takes for a string start hides the brackets that follow; the tree
  // builder's own depth limit still stops yaml-cpp's recursion.
  const ScratchDir dir;
  const std::string path = dir.write("hidden.yaml", "a: b'\nc: " + std::string(20000, '[') + "\n");
  EXPECT_THAT(load_error(file_request(path)),
              AnyOf(HasSubstr("nesting deeper than 64 levels"), HasSubstr("malformed YAML")));
}

TEST(ConfigHostileYaml, BillionLaughsIsRefusedAtTheFirstAnchor) {
  const ScratchDir dir;
  std::string text =
      "a: &a [\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\"]\n";
  for (char c = 'b'; c <= 'z'; ++c) {
    text += std::string(1, c) + ": &" + c + " [";
    for (int i = 0; i < 9; ++i) text += std::string(i ? "," : "") + "*" + static_cast<char>(c - 1);
    text += "]\n";
  }
  const std::string path = dir.write("lol.yaml", text);
  EXPECT_THAT(load_error(file_request(path)),
              AllOf(HasSubstr("anchors and aliases are not accepted"), HasSubstr(path + ":1")));
}

TEST(ConfigHostileYaml, SeededBinaryGarbage) {
  const ScratchDir dir;
  std::mt19937 rng{42};
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 50; ++trial) {
    std::string text(static_cast<std::size_t>(64 + trial * 97), '\0');
    for (char& c : text) c = static_cast<char>(byte(rng));
    const std::string path = dir.write("garbage.yaml", text);
    EXPECT_THAT(load_error(file_request(path)), HasSubstr(path + ":")) << "trial " << trial;
  }
}

TEST(ConfigHostileYaml, ManyDistinctKeysDoNotTakeQuadraticTime) {
  // 80000 keys in one mapping: a quadratic duplicate check would take minutes.
  const ScratchDir dir;
  std::string text = "sim:\n";
  for (int i = 0; i < 80000; ++i) text += "  k" + std::to_string(i) + ": 1\n";
  const std::string path = dir.write("keys.yaml", text);
  EXPECT_THAT(load_error(file_request(path)), HasSubstr("unknown key sim.k0"));
}

TEST(ConfigHostileYaml, SeededMutationsOfThePresetsNeverEscapeAsAnythingElse) {
  // Byte flips, YAML punctuation and truncations of valid files reach yaml-cpp's error paths;
  // every outcome must be a load or a ConfigError (load_error would flag anything else).
  const ScratchDir dir;
  std::mt19937 rng{42};
  const std::string punctuation = "[]{}:,-?&*!|>'\"#%@`\t\n \\";
  int refused = 0;
  int loaded = 0;
  constexpr int kTrials = 1000;
  for (int trial = 0; trial < kTrials; ++trial) {
    const detail::BuiltinPreset& p = detail::builtin_presets()[static_cast<std::size_t>(trial) %
                                                               detail::builtin_presets().size()];
    std::string text(p.text);
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const std::size_t at = rng() % text.size();
      switch (rng() % 4) {
        case 0:
          text[at] = punctuation[rng() % punctuation.size()];
          break;
        case 1:
          text.insert(at, 1, punctuation[rng() % punctuation.size()]);
          break;
        case 2:
          text.erase(at, 1 + rng() % 8);
          break;
        default:
          text.resize(at);
          break;
      }
      if (text.empty()) text = "x";
    }
    const std::string path = dir.write("mutant.yaml", text);
    try {
      static_cast<void>(load(file_request(path)));
      ++loaded;
    } catch (const ConfigError& e) {
      ++refused;
      EXPECT_THAT(std::string(e.what()), HasSubstr(path)) << "trial " << trial;
    }
  }
  EXPECT_EQ(loaded + refused, kTrials);
  // Most mutants must reach an error path, or this exercises nothing.
  EXPECT_GT(refused, kTrials / 3);
  EXPECT_GT(loaded, 0);
}

// ---- --set errors ------------------------------------------------------------------------

TEST(ConfigSetErrors, EveryMessageNamesTheSetAsItsSource) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"plant.modes", "expected key.path=value, e.g. loop.period_ms=10 (--set plant.modes)"},
      {"=4", "the key before '=' is empty (--set =4)"},
      {"plant.mode=4", "unknown key plant.mode, did you mean plant.modes? (--set plant.mode=4)"},
      {"controller.setpoint_deg=3",
       "unknown key controller.setpoint_deg, did you mean motion.setpoint_deg?"},
      {"plant.modes=four",
       "plant.modes (four) must be an integer in 1..10 (--set plant.modes=four)"},
      {"plant.modes=11", "plant.modes (11) must be in 1..10 (--set plant.modes=11)"},
      {"plant.modes=",
       "plant.modes has no value: expected an integer in 1..10 (--set plant.modes=)"},
      {"plant.beam.length_m=.inf",
       "plant.beam.length_m (.inf) must be a finite number > 0 [m], not "
       "NaN or infinite (--set plant.beam.length_m=.inf)"},
      {"plant.beam.length_m=nan", "must be a finite number > 0 [m], not NaN or infinite"},
      {"loop.period_ms=[10]",
       "loop.period_ms (a sequence) must be a finite number in (0, 1000] [ms]"},
      {"plant.beam=3", "plant.beam must be a mapping of its keys"},
      {"preset=paper-simulation", "preset selects the base layer and cannot be changed by --set"},
      {"plant.pzt.sites.2.start_m=0.3",
       "plant.pzt.sites.2: there is no such site (plant.pzt.sites has 2 sites); to add sites, set "
       "the whole list (--set plant.pzt.sites.2.start_m=0.3)"},
      {"plant.pzt.sites.first.start_m=0.3", "elements of plant.pzt.sites are addressed by index"},
      {"plant.pzt.sites.0.begin_m=0.3", "unknown key plant.pzt.sites.0.begin_m"},
      {"plant.pzt.sites.0.films=3", "plant.pzt.sites.0.films (3) must be in 1..2"},
      {"plant.pzt.sites=[{start_m: 0.08}]",
       "plant.pzt.sites.0.length_m is missing: expected a finite number > 0 [m]"},
      {"plant.pzt.sites={start_m: 0.08}", "plant.pzt.sites (a mapping) must be a sequence"},
      {"plant.pzt.sites.0=4",
       "plant.pzt.sites.0 must be a mapping of start_m, length_m, films, "
       "polarity, not a scalar"},
      {"rig_name=[unclosed", "malformed YAML: "},
      {"rig_name=&a x", "anchors and aliases are not accepted"},
      {"plant.beam={length_m: 1, length_m: 2}", "duplicate key length_m"},
      {"motion.setpoint_deg=" + std::string(1000, '['), "nesting deeper than 64 levels"},
      {"daq.backend=comdi", "daq.backend (comdi) must be one of sim|comedi; did you mean comedi?"},
      {"controller.scheme=mp",
       "controller.scheme (mp) must be one of NC|MC|PC|MP|MIMO; did you "
       "mean MP?"},
      {"daq.device=", "daq.device has no value: expected a non-empty string"},
      {"daq.device=\"\"", "daq.device (\"\") must be a non-empty string"},
  };
  for (const auto& [assignment, fragment] : cases) {
    SCOPED_TRACE(assignment);
    const std::string message = load_error(set_request({assignment}));
    EXPECT_THAT(message, HasSubstr(fragment));
    EXPECT_THAT(message, HasSubstr("(--set "));
    EXPECT_THAT(message, Not(HasSubstr(".yaml:")));
  }
}

TEST(ConfigSetErrors, CrossFieldCheckBlamesTheSetThatBrokeIt) {
  const ScratchDir dir;
  LoadRequest r = file_request(dir.write("rig.yaml",
                                         "controller:\n  prediction_horizon:\n"
                                         "    theta: 10\n    vibration: 15\n"));
  r.overrides = {"controller.move_horizon.motor=12"};
  EXPECT_EQ(load_error(r),
            "controller.move_horizon.motor (12) must be <= controller.prediction_horizon.theta "
            "(10) (--set controller.move_horizon.motor=12)");
}

TEST(ConfigSetErrors, CrossFieldCheckBlamesTheFileLineOverThePreset) {
  const ScratchDir dir;
  const std::string path = dir.write("rig.yaml", "loop:\n  period_ms: 2.5\n");
  EXPECT_EQ(load_error(file_request(path)),
            "sim.substep_ms (1) must divide loop.period_ms (2.5) into whole sub-steps (it gives "
            "2.5) (" +
                path + ":2)");
}

TEST(ConfigSetErrors, UnknownPresetRequested) {
  LoadRequest r;
  r.preset = "paper";
  EXPECT_EQ(load_error(r),
            "unknown preset paper, did you mean paper-simulation? (built-in presets: lab-rig, "
            "paper-simulation) (--preset)");
}

TEST(ConfigSetErrors, LongUserTextIsShortenedInMessages) {
  const std::string key(5000, 'k');
  const std::string message = load_error(set_request({key + "=1"}));
  EXPECT_THAT(message, HasSubstr("unknown key kkkk"));
  constexpr std::size_t kMaxMessage = 400;  // two shortened echoes plus the key list
  EXPECT_LT(message.size(), kMaxMessage);
}

}  // namespace
}  // namespace flexctl::config
