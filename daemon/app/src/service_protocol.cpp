#include "flexctl/app/service_protocol.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <vector>

namespace flexctl::app {

namespace {

/// Well-formed UTF-8 (no overlongs, no surrogates, at most U+10FFFF).
bool valid_utf8(std::string_view s) noexcept {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    std::uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0u) == 0xC0u) {
      n = 1;
      cp = c & 0x1Fu;
    } else if ((c & 0xF0u) == 0xE0u) {
      n = 2;
      cp = c & 0x0Fu;
    } else if ((c & 0xF8u) == 0xF0u) {
      n = 3;
      cp = c & 0x07u;
    } else {
      return false;
    }
    if (i + n >= s.size()) return false;  // truncated sequence
    for (std::size_t k = 1; k <= n; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0u) != 0x80u) return false;
      cp = (cp << 6) | (cc & 0x3Fu);
    }
    constexpr std::uint32_t kMin[4] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += n + 1;
  }
  return true;
}

std::optional<double> parse_number(std::string_view tok) noexcept {
  double v = 0.0;
  const char* end = tok.data() + tok.size();
  const auto r = std::from_chars(tok.data(), end, v);
  if (r.ec != std::errc() || r.ptr != end || !std::isfinite(v)) return std::nullopt;
  return v;
}

}  // namespace

ParseResult parse_request(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  if (line.size() > kMaxRequestBytes) {
    return "request longer than " + std::to_string(kMaxRequestBytes) + " bytes";
  }
  if (!valid_utf8(line)) return std::string("request is not valid UTF-8");
  for (const char ch : line) {
    const auto c = static_cast<unsigned char>(ch);
    if ((c < 0x20 && c != '\t') || c == 0x7F) return std::string("request contains control bytes");
  }
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    const std::size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  if (words.empty()) return std::string("empty request");
  const std::string_view cmd = words[0];
  Request req;
  auto no_args = [&](Request::Kind kind) -> ParseResult {
    if (words.size() > 1) return std::string(cmd) + " takes no arguments";
    req.kind = kind;
    return req;
  };
  if (cmd == "stop") return no_args(Request::Kind::kStop);
  if (cmd == "identify") return no_args(Request::Kind::kIdentify);
  if (cmd == "status") {
    if (words.size() == 2 && words[1] == "text") {
      req.kind = Request::Kind::kStatus;
      req.text = true;
      return req;
    }
    return no_args(Request::Kind::kStatus);
  }
  if (cmd == "run") {
    if (words.size() < 2 || words.size() > 4) {
      return std::string("usage: run <NC|MC|PC|MP|MIMO> [setpoint_deg] [duration_s]");
    }
    const std::string_view s = words[1];
    if (std::find(mpc::kSchemeNames.begin(), mpc::kSchemeNames.end(), s) ==
        mpc::kSchemeNames.end()) {
      return "unknown scheme '" + std::string(s) + "' (" + mpc::scheme_name_list() + ")";
    }
    req.kind = Request::Kind::kRun;
    req.scheme = mpc::parse_scheme(s);
    if (words.size() >= 3) {
      req.setpoint_deg = parse_number(words[2]);
      if (!req.setpoint_deg) return "setpoint_deg '" + std::string(words[2]) + "' is not a number";
    }
    if (words.size() == 4) {
      req.duration_s = parse_number(words[3]);
      if (!req.duration_s || *req.duration_s < 0.0) {
        return "duration_s '" + std::string(words[3]) + "' is not a number >= 0";
      }
    }
    return req;
  }
  std::string shown(cmd.substr(0, 32));
  return "unknown command '" + shown + "' (run, identify, stop, status)";
}

}  // namespace flexctl::app
