// The YAML layer reports its own errors: a YamlError names the source and the line. The config
// layer passes their text on unchanged, as a ConfigError.

#include "yaml_tree.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <string_view>
#include <type_traits>

#include "config_test_util.hpp"
#include "flexctl/config/config.hpp"

namespace flexctl::config {
namespace {

using detail::Source;
using detail::YamlError;
using test::file_request;
using test::load_error;
using test::ScratchDir;
using test::set_request;
using ::testing::EndsWith;

// The YAML layer sits below the config layer and must not depend on it.
static_assert(!std::is_base_of_v<ConfigError, YamlError>);

/// The YamlError of a parse that must fail; records a failure if it parses or throws another type.
YamlError parse_error(std::string_view text, const Source& source) {
  try {
    static_cast<void>(detail::parse_yaml(text, source));
  } catch (const YamlError& e) {
    return e;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected YamlError, got another exception: " << e.what();
    return {"", source, 0};
  }
  ADD_FAILURE() << "expected YamlError, but the text parsed";
  return {"", source, 0};
}

TEST(YamlError, CarriesTheFileAndTheLine) {
  const YamlError e = parse_error("plant:\n  modes: 4\n  modes: 5\n", {"rig.yaml", true});
  EXPECT_EQ(e.source_name(), "rig.yaml");
  EXPECT_EQ(e.line(), 3);
  EXPECT_STREQ(e.what(), "duplicate key plant.modes (first at line 2) (rig.yaml:3)");
}

TEST(YamlError, LineOfAQuoteLeftOpenIsWhereTheQuoteStarts) {
  const YamlError e =
      parse_error("rig_name: lab\nloop:\n  realtime: \"enforce\n", {"rig.yaml", true});
  EXPECT_EQ(e.line(), 3);
  EXPECT_THAT(e.what(), EndsWith(" (rig.yaml:3)"));
}

TEST(YamlError, SourceWithoutLinesReportsLineZero) {
  const YamlError e = parse_error("[1", {"--set plant.modes=[1", false});
  EXPECT_EQ(e.source_name(), "--set plant.modes=[1");
  EXPECT_EQ(e.line(), 0);
  EXPECT_THAT(e.what(), EndsWith(" (--set plant.modes=[1)"));
}

TEST(YamlError, ErrorAboutTheWholeTextHasNoLine) {
  const YamlError e = parse_error(std::string(detail::kMaxTextBytes + 1, '#'), {"rig.yaml", true});
  EXPECT_EQ(e.line(), 0);
  EXPECT_THAT(e.what(), EndsWith(" bytes are accepted (rig.yaml)"));
}

TEST(YamlError, ConfigLayerPassesTheTextOnUnchanged) {
  const ScratchDir dir;
  const std::string text = "loop:\n  period_ms: 10\n  period_ms: 5\n";
  const std::string path = dir.write("rig.yaml", text);
  EXPECT_EQ(load_error(file_request(path)), parse_error(text, {path, true}).what());
  EXPECT_EQ(load_error(set_request({"plant.modes=[1"})),
            parse_error("[1", {"--set plant.modes=[1", false}).what());
}

}  // namespace
}  // namespace flexctl::config
