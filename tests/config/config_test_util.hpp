#pragma once

// Helpers shared by the config tests: a per-test scratch directory and error capture.

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/config/config.hpp"

namespace flexctl::config::test {

/// A fresh directory per test, removed afterwards. Named after the test and the process so that
/// ctest can run the test executables in parallel.
class ScratchDir {
 public:
  ScratchDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    path_ = std::filesystem::temp_directory_path() /
            ("flexctl_config_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;

  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

  /// Writes `text` to `name` in the directory and returns the full path.
  std::string write(const std::string& name, std::string_view text) const {
    const std::filesystem::path file = path_ / name;
    std::ofstream out(file, std::ios::binary);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    return file.string();
  }

 private:
  std::filesystem::path path_;
};

/// The ConfigError message of a load that must fail; records a failure if it succeeds or throws
/// anything else.
inline std::string load_error(const LoadRequest& request) {
  try {
    static_cast<void>(load(request));
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected ConfigError, got another exception: " << e.what();
    return {};
  }
  ADD_FAILURE() << "expected ConfigError, but the configuration loaded";
  return {};
}

inline LoadRequest file_request(const std::string& file) {
  LoadRequest r;
  r.config_file = file;
  return r;
}

inline LoadRequest set_request(std::vector<std::string> overrides, std::string preset = {}) {
  LoadRequest r;
  r.preset = std::move(preset);
  r.overrides = std::move(overrides);
  return r;
}

inline std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace flexctl::config::test
