// The control socket's request parser (JSON lines, docs/protocol.md): each line of the input is
// one request, as a client would send it. parse_request never throws; it answers a request or
// a ProtocolError. Every error answer must itself be a JSON line a client can read back, with
// the message it was made of (a message quotes a piece of the request, which may be any bytes).
//
// fuzz-links: flexctl::app

#include <cstddef>
#include <cstdint>
#include <string>
#include <variant>

#include "flexctl/app/json_reader.hpp"
#include "flexctl/app/service_protocol.hpp"
#include "fuzz.hpp"

namespace {

using flexctl::app::JsonValue;
using flexctl::app::ProtocolError;

void check_error_answer(const ProtocolError& e) {
  const std::string answer = flexctl::app::error_answer(e);
  if (answer.find('\n') != std::string::npos) {
    flexctl::fuzz::fuzz_bug("an error answer is more than one line", answer);
  }
  auto parsed = flexctl::app::parse_json(answer, {.max_bytes = answer.size()});
  if (const auto* err = std::get_if<std::string>(&parsed)) {
    flexctl::fuzz::fuzz_bug("an error answer is not JSON a client can read: " + *err, answer);
  }
  const JsonValue& v = std::get<JsonValue>(parsed);
  const JsonValue* error = v.is_object() ? v.find("error") : nullptr;
  const JsonValue* message =
      error != nullptr && error->is_object() ? error->find("message") : nullptr;
  if (message == nullptr || !message->is_string() || message->as_string() != e.message) {
    flexctl::fuzz::fuzz_bug("an error answer does not carry its message", answer);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // An exception escaping parse_request ends the fuzzer as a crash (std::terminate): it has
  // none to throw, the socket thread would die of it.
  for (const std::string& line : flexctl::fuzz::lines_of(flexctl::fuzz::as_text(data, size))) {
    const auto r = flexctl::app::parse_request(line);
    if (const auto* e = std::get_if<ProtocolError>(&r)) check_error_answer(*e);
  }
  return 0;
}
