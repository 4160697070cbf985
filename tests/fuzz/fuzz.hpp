#pragma once

// What every harness under tests/fuzz/ shares. A harness is one file, <name>/harness.cpp,
// defining LLVMFuzzerTestOneInput and naming the libraries it needs in a line
// `// fuzz-links: flexctl::config`, beside its seed corpus <name>/seeds.
// tests/fuzz/CMakeLists.txt finds it and builds it twice: as a libFuzzer target in the clang
// build (FLEXCTL_FUZZ) and as a ctest that replays <name>/seeds in every other build
// (replay_main.cpp stands in for libFuzzer's main).
//
// The contract a harness checks: an input is either accepted or refused with the error type the
// parser documents for user mistakes; any other exception, a crash, a sanitizer report or a
// broken round trip is a bug, and `fuzz_bug` turns it into an abort that libFuzzer saves as a
// crash-<sha1> input.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <string_view>
#include <vector>

namespace flexctl::fuzz {

/// The input as text (not NUL-terminated; may hold any byte).
[[nodiscard]] inline std::string_view as_text(const std::uint8_t* data, std::size_t size) noexcept {
  return {reinterpret_cast<const char*>(data), size};
}

/// The input's lines, split at '\n' (no line for an empty input; a trailing '\n' ends the last
/// line rather than starting an empty one).
[[nodiscard]] inline std::vector<std::string> lines_of(std::string_view text) {
  std::vector<std::string> out;
  while (!text.empty()) {
    const std::size_t eol = text.find('\n');
    out.emplace_back(text.substr(0, eol));
    if (eol == std::string_view::npos) break;
    text.remove_prefix(eol + 1);
  }
  return out;
}

/// Reports a bug found by the harness and aborts, so that libFuzzer keeps the input.
[[noreturn]] inline void fuzz_bug(std::string_view what, std::string_view detail = {}) {
  std::fprintf(stderr, "fuzz: BUG: %.*s\n", static_cast<int>(what.size()), what.data());
  if (!detail.empty()) {
    std::fprintf(stderr, "%.*s\n", static_cast<int>(detail.size()), detail.data());
  }
  std::abort();
}

/// Runs `parse`; returns true when it succeeded, false when it threw `Refusal` (the documented
/// way to refuse a user's input). Any other exception is a bug.
template <class Refusal, class Parse>
[[nodiscard]] bool accepted(Parse&& parse) {
  try {
    parse();
    return true;
  } catch (const Refusal&) {
    return false;
  } catch (const std::exception& e) {
    fuzz_bug("an exception other than the parser's refusal escaped", e.what());
  } catch (...) {
    fuzz_bug("a non-standard exception escaped");
  }
}

/// The round trip of an accepted input: `written`, what the writer made of it, must be accepted
/// by `read` again, and `write` of that must give `written` back. A failure is a bug, told as
/// `what` ("to_yaml of a loaded configuration") and what went wrong.
template <class Refusal, class Read, class Write>
void expect_round_trip(const std::string& written, Read&& read, Write&& write,
                       std::string_view what) {
  const auto again = [&] {
    try {
      return read(written);
    } catch (const Refusal& e) {
      fuzz_bug(std::string(what) + " is refused when read back", e.what());
    }
  }();
  if (write(again) != written) {
    fuzz_bug(std::string(what) + " reads back to something else", written);
  }
}

}  // namespace flexctl::fuzz
