#include "flexctl/app/service_protocol.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "flexctl/app/json.hpp"
#include "flexctl/app/json_reader.hpp"

namespace flexctl::app {

std::string_view to_string(ErrorCode c) noexcept {
  switch (c) {
    case ErrorCode::kBadRequest:
      return "bad_request";
    case ErrorCode::kBusy:
      return "busy";
    case ErrorCode::kRefused:
      return "refused";
    case ErrorCode::kNotRunning:
      return "not_running";
    case ErrorCode::kInternal:
      return "internal";
  }
  return "internal";
}

std::string error_answer(const ProtocolError& e) {
  JsonWriter j;
  j.begin_object().key("ok").value(false).key("error").begin_object();
  j.key("code").value(to_string(e.code)).key("message").value(e.message);
  j.end_object().end_object();
  return j.str();
}

namespace {

struct Command {
  std::string_view name;
  Request::Kind kind;
  std::array<std::string_view, 5> members;  // besides "cmd"; unused entries are empty
};

constexpr std::array<Command, 6> kCommands = {{
    {"hello", Request::Kind::kHello, {}},
    {"status", Request::Kind::kStatus, {"text"}},
    {"run", Request::Kind::kRun, {"scheme", "setpoint_deg", "duration_s", "model", "force"}},
    {"identify", Request::Kind::kIdentify, {}},
    {"stop", Request::Kind::kStop, {}},
    {"setpoint", Request::Kind::kSetpoint, {"deg"}},
}};

ProtocolError bad(std::string message) { return {ErrorCode::kBadRequest, std::move(message)}; }

/// A member of the wrong type, named with what it must be.
ProtocolError wrong_type(std::string_view member, std::string_view expected, const JsonValue& v) {
  return bad(std::string(member) + " must be " + std::string(expected) + ", not " +
             std::string(to_string(v.type())));
}

std::string command_list() {
  std::string s;
  for (const Command& c : kCommands) {
    if (!s.empty()) s += ", ";
    s += c.name;
  }
  return s;
}

}  // namespace

std::variant<Request, ProtocolError> parse_request(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  if (line.size() > kMaxRequestBytes) {
    return bad("request longer than " + std::to_string(kMaxRequestBytes) + " bytes");
  }
  if (line.find_first_not_of(" \t") == std::string_view::npos) return bad("empty request");
  auto parsed =
      parse_json(line, JsonLimits{.max_depth = 2, .max_items = 16, .max_bytes = kMaxRequestBytes});
  if (auto* err = std::get_if<std::string>(&parsed)) return bad("not JSON: " + *err);
  const JsonValue& v = std::get<JsonValue>(parsed);
  if (!v.is_object())
    return bad("a request is a JSON object, not " + std::string(to_string(v.type())));
  const JsonValue* cmd = v.find("cmd");
  if (cmd == nullptr) return bad("the request has no \"cmd\" (" + command_list() + ")");
  if (!cmd->is_string()) return wrong_type("cmd", "a string", *cmd);
  const auto it = std::find_if(kCommands.begin(), kCommands.end(),
                               [&](const Command& c) { return c.name == cmd->as_string(); });
  if (it == kCommands.end()) {
    return bad("unknown command \"" + cmd->as_string().substr(0, 32) + "\" (" + command_list() +
               ")");
  }
  for (const JsonValue::Member& m : v.members()) {
    if (m.first == "cmd") continue;
    if (m.first.empty() ||
        std::find(it->members.begin(), it->members.end(), m.first) == it->members.end()) {
      return bad(std::string(it->name) + " has no member \"" + m.first.substr(0, 32) + "\"");
    }
  }
  Request req;
  req.kind = it->kind;
  const auto number =
      [&](std::string_view name) -> std::variant<std::optional<double>, ProtocolError> {
    const JsonValue* m = v.find(name);
    if (m == nullptr) return std::optional<double>();
    if (!m->is_number()) return wrong_type(name, "a number", *m);
    return std::optional<double>(m->as_number());
  };
  switch (req.kind) {
    case Request::Kind::kHello:
    case Request::Kind::kIdentify:
    case Request::Kind::kStop:
      break;
    case Request::Kind::kStatus:
      if (const JsonValue* t = v.find("text")) {
        if (!t->is_bool()) return wrong_type("text", "true or false", *t);
        req.text = t->as_bool();
      }
      break;
    case Request::Kind::kRun: {
      const JsonValue* s = v.find("scheme");
      if (s == nullptr) return bad("run needs a \"scheme\" (" + mpc::scheme_name_list() + ")");
      if (!s->is_string()) return wrong_type("scheme", "a string", *s);
      if (std::find(mpc::kSchemeNames.begin(), mpc::kSchemeNames.end(), s->as_string()) ==
          mpc::kSchemeNames.end()) {
        return bad("unknown scheme \"" + s->as_string().substr(0, 32) + "\" (" +
                   mpc::scheme_name_list() + ")");
      }
      req.scheme = mpc::parse_scheme(s->as_string());
      auto sp = number("setpoint_deg");
      if (auto* e = std::get_if<ProtocolError>(&sp)) return *e;
      req.setpoint_deg = std::get<std::optional<double>>(sp);
      auto d = number("duration_s");
      if (auto* e = std::get_if<ProtocolError>(&d)) return *e;
      if (const auto& dv = std::get<std::optional<double>>(d)) {
        if (!(*dv >= 0.0)) return bad("duration_s must be >= 0 (0 = until stopped)");
        req.duration_s = *dv;
      }
      if (const JsonValue* m = v.find("model")) {
        if (!m->is_string()) return wrong_type("model", "a string", *m);
        req.model = m->as_string();
      }
      if (const JsonValue* f = v.find("force")) {
        if (!f->is_bool()) return wrong_type("force", "true or false", *f);
        req.force = f->as_bool();
      }
      break;
    }
    case Request::Kind::kSetpoint: {
      auto sp = number("deg");
      if (auto* e = std::get_if<ProtocolError>(&sp)) return *e;
      req.setpoint_deg = std::get<std::optional<double>>(sp);
      if (!req.setpoint_deg) return bad("setpoint needs \"deg\", the new setpoint in degrees");
      break;
    }
  }
  return req;
}

}  // namespace flexctl::app
