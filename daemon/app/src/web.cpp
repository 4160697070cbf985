#include "flexctl/app/web.hpp"

#include <spdlog/spdlog.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include "flexctl/app/client.hpp"
#include "flexctl/app/daq_lock.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/service_protocol.hpp"
// Last: httplib.h brings <resolv.h>, whose `_res` macro breaks Eigen's headers (through
// service_protocol.hpp) when they come after it.
#include <httplib.h>

namespace flexctl::app {

namespace {

using Clock = std::chrono::steady_clock;

/// Events kept for streams that fell a little behind (1 s at 50 Hz).
constexpr std::size_t kEventRing = 50;
/// A stream with nothing new sends a comment this often, so proxies and the browser see it live.
constexpr std::chrono::milliseconds kPingPeriod{1000};
/// Wait before connecting again after the service went away.
constexpr std::chrono::milliseconds kReconnectDelay{500};
/// The service's socket: receive timeout. Events come at >= 1 Hz, so silence this long means a
/// hung or restarted service.
constexpr std::chrono::milliseconds kServiceTimeout{3000};
/// The header every control request carries: a cross-site form cannot set it, and a script on
/// another origin that sets it needs a CORS preflight, which the bridge never approves.
constexpr const char* kControlHeader = "X-Flexctl";

std::string errno_text(int err) { return std::strerror(err); }

/// The latest events of the service's subscription, for any number of streams.
class EventHub {
 public:
  /// The event after `seen` (and those after it in the ring), waiting at most `timeout`. An
  /// event that left the ring is skipped: a stream that falls behind loses events, it never
  /// holds the hub up. Returns false on timeout.
  bool wait_after(std::uint64_t& seen, std::vector<std::string>& out,
                  std::chrono::milliseconds timeout) {
    std::unique_lock lk(m_);
    if (!cv_.wait_for(lk, timeout, [&] { return seq_ > seen || quit_; }) || quit_) return false;
    const std::uint64_t first = seq_ - ring_.size() + 1;  // seq of ring_.front()
    for (std::uint64_t s = std::max(seen + 1, first); s <= seq_; ++s) {
      out.push_back(ring_[s - first]);
    }
    seen = seq_;
    return true;
  }

  void push(std::string event) {
    {
      std::lock_guard lk(m_);
      ring_.push_back(std::move(event));
      if (ring_.size() > kEventRing) ring_.pop_front();
      ++seq_;
    }
    cv_.notify_all();
  }

  [[nodiscard]] std::uint64_t seq() const {
    std::lock_guard lk(m_);
    return seq_;
  }
  [[nodiscard]] std::string hello() const {
    std::lock_guard lk(m_);
    return hello_;
  }
  void set_hello(std::string h) {
    std::lock_guard lk(m_);
    hello_ = std::move(h);
  }
  void quit() {
    {
      std::lock_guard lk(m_);
      quit_ = true;
    }
    cv_.notify_all();
  }
  [[nodiscard]] bool quitting() const {
    std::lock_guard lk(m_);
    return quit_;
  }

 private:
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::deque<std::string> ring_;
  std::uint64_t seq_ = 0;
  std::string hello_ = R"({"ok":false,"connected":false})";
  bool quit_ = false;
};

/// A token bucket: `rate` requests a second after a burst of as many.
class RateLimit {
 public:
  explicit RateLimit(double rate) : rate_(rate), tokens_(rate), last_(Clock::now()) {}
  bool take() {
    std::lock_guard lk(m_);
    const Clock::time_point now = Clock::now();
    tokens_ = std::min(rate_, tokens_ + rate_ * std::chrono::duration<double>(now - last_).count());
    last_ = now;
    if (tokens_ < 1.0) return false;
    tokens_ -= 1.0;
    return true;
  }

 private:
  std::mutex m_;
  double rate_;
  double tokens_;
  Clock::time_point last_;
};

/// Writes the token file: mode 0640 from its creation, the group of its directory (the
/// service's group on the lab PC), replaced atomically.
void write_token_file(const std::filesystem::path& path, const std::string& token) {
  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  struct stat ds {};
  if (::stat(dir.c_str(), &ds) != 0 || !S_ISDIR(ds.st_mode)) {
    throw std::invalid_argument("--token-file " + path.string() + ": directory " + dir.string() +
                                " does not exist");
  }
  const std::filesystem::path tmp = path.string() + ".new";
  const mode_t old_mask = ::umask(0137);
  FILE* f = std::fopen(tmp.c_str(), "w");
  ::umask(old_mask);
  if (f == nullptr) {
    throw std::invalid_argument("cannot write the token file " + tmp.string() + ": " +
                                errno_text(errno));
  }
  const bool ok = std::fputs((token + "\n").c_str(), f) >= 0;
  if (std::fclose(f) != 0 || !ok) {
    throw std::runtime_error("writing the token file " + tmp.string() + " failed");
  }
  if (::chmod(tmp.c_str(), 0640) != 0 ||
      ::chown(tmp.c_str(), static_cast<uid_t>(-1), ds.st_gid) != 0) {
    spdlog::warn("cannot give {} mode 0640 and the group of {} (gid {}): {}", tmp.string(),
                 dir.string(), ds.st_gid, errno_text(errno));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    throw std::runtime_error("rename " + tmp.string() + ": " + errno_text(errno));
  }
}

std::string error_json(std::string_view code, std::string_view message) {
  JsonWriter j;
  j.begin_object().key("ok").value(false).key("error").begin_object();
  j.key("code").value(code).key("message").value(message);
  j.end_object().end_object();
  return j.str();
}

void reply(httplib::Response& res, int status, std::string_view code, std::string_view message) {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(error_json(code, message), "application/json");
}

/// The HTTP status of a service error code.
int http_status_of(const std::string& code) {
  if (code == "bad_request") return 400;
  if (code == "busy" || code == "not_running") return 409;
  if (code == "refused") return 422;
  return 500;
}

/// The protocol line of a control request: the body's members (a JSON object, possibly empty)
/// behind `"cmd":<cmd>`, checked by the protocol's own parser, so the bridge and the service
/// share one definition of what a request may hold. Empty, with `why` set, when refused.
std::string control_line(std::string_view cmd, const std::string& body, Request::Kind kind,
                         std::string& why) {
  std::string_view b = body;
  const auto first = b.find_first_not_of(" \t\r\n");
  if (first == std::string_view::npos) {
    b = "{}";
  } else {
    b.remove_prefix(first);
    b.remove_suffix(b.size() - (b.find_last_not_of(" \t\r\n") + 1));
  }
  if (b.size() < 2 || b.front() != '{' || b.back() != '}') {
    why = "the body must be a JSON object";
    return {};
  }
  std::string_view inner = b.substr(1, b.size() - 2);
  const bool empty = inner.find_first_not_of(" \t\r\n") == std::string_view::npos;
  std::string line = "{\"cmd\":\"" + std::string(cmd) + "\"";
  if (!empty) line += "," + std::string(inner);
  line += "}";
  const auto parsed = parse_request(line);
  if (const auto* e = std::get_if<ProtocolError>(&parsed)) {
    why = e->message;
    return {};
  }
  if (std::get<Request>(parsed).kind != kind) {  // a body that smuggled its own "cmd"
    why = "the body must not name a command";
    return {};
  }
  return line;
}

/// Past runs listed at most [runs], newest first; a run file embedded at most [bytes].
constexpr std::size_t kMaxListedRuns = 50;
constexpr std::uintmax_t kMaxEmbeddedFile = 64 * 1024;

/// A small JSON file of a run, checked to be JSON before it is embedded; else null.
std::string json_file_or_null(const std::filesystem::path& p) {
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(p, ec);
  if (ec || size > kMaxEmbeddedFile) return "null";
  std::string text(static_cast<std::size_t>(size), '\0');
  FILE* f = std::fopen(p.c_str(), "r");
  if (f == nullptr) return "null";
  const std::size_t got = std::fread(text.data(), 1, text.size(), f);
  std::fclose(f);
  text.resize(got);
  const auto parsed =
      parse_json(text, JsonLimits{.max_depth = 16, .max_items = 1u << 16, .max_bytes = size});
  return std::holds_alternative<JsonValue>(parsed) ? text : "null";
}

/// `{"runs":[{"name","run":<run.json>,"metrics":<metrics.json>,"files":[...]}...]}`, newest
/// first (the names start with their UTC time).
std::string runs_json(const std::filesystem::path& runs_dir) {
  std::vector<std::filesystem::path> dirs;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(runs_dir, ec)) {
    if (e.is_directory(ec)) dirs.push_back(e.path());
  }
  std::sort(dirs.begin(), dirs.end(), std::greater<>());
  if (dirs.size() > kMaxListedRuns) dirs.resize(kMaxListedRuns);
  JsonWriter j;
  j.begin_object().key("runs").begin_array();
  for (const std::filesystem::path& d : dirs) {
    j.begin_object().key("name").value(d.filename().string());
    j.key("run").raw(json_file_or_null(d / "run.json"));
    j.key("metrics").raw(json_file_or_null(d / "metrics.json"));
    j.key("files").begin_array();
    std::vector<std::string> files;
    for (const auto& f : std::filesystem::directory_iterator(d, ec)) {
      if (f.is_regular_file(ec)) files.push_back(f.path().filename().string());
    }
    std::sort(files.begin(), files.end());
    for (const std::string& f : files) j.value(f);
    j.end_array().end_object();
  }
  j.end_array().end_object();
  return j.str();
}

}  // namespace

void parse_listen(std::string_view listen, WebOptions& opt) {
  const auto colon = listen.rfind(':');
  if (colon == std::string_view::npos || colon == 0) {
    throw std::invalid_argument("--listen '" + std::string(listen) +
                                "' must be ADDR:PORT (e.g. 127.0.0.1:8080)");
  }
  int port = 0;
  const std::string_view p = listen.substr(colon + 1);
  const auto [ptr, ec] = std::from_chars(p.data(), p.data() + p.size(), port);
  if (ec != std::errc() || ptr != p.data() + p.size() || port < 1 || port > 65535) {
    throw std::invalid_argument("--listen '" + std::string(listen) + "': port '" + std::string(p) +
                                "' must be a number from 1 to 65535");
  }
  opt.host = std::string(listen.substr(0, colon));
  opt.port = port;
}

bool host_allowed(std::string_view host_header, const WebOptions& opt) {
  const std::string port = ":" + std::to_string(opt.port);
  if (host_header == opt.host + port) return true;
  const bool loopback = opt.host == "127.0.0.1" || opt.host == "localhost";
  return loopback && (host_header == "localhost" + port || host_header == "127.0.0.1" + port);
}

bool equal_constant_time(std::string_view a, std::string_view b) noexcept {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  }
  return diff == 0;
}

std::string new_token() {
  unsigned char bytes[32];
  std::size_t got = 0;
  while (got < sizeof bytes) {
    const ssize_t n = ::getrandom(bytes + got, sizeof bytes - got, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("getrandom: " + errno_text(errno));
    }
    got += static_cast<std::size_t>(n);
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string t;
  for (const unsigned char c : bytes) {
    t += kHex[c >> 4];
    t += kHex[c & 15];
  }
  return t;
}

struct WebBridge::Impl {
  explicit Impl(WebOptions o) : opt(std::move(o)), limit(opt.max_requests_per_s) {
    if (!std::filesystem::is_regular_file(opt.assets_dir / "index.html")) {
      throw std::invalid_argument("--assets " + opt.assets_dir.string() +
                                  " has no index.html (the page of flexctl web)");
    }
    if (!std::filesystem::is_regular_file(opt.chartjs_dir / "chart.min.js")) {
      throw std::invalid_argument("--chartjs " + opt.chartjs_dir.string() +
                                  " has no chart.min.js (install libjs-chart.js)");
    }
    if (opt.token_file.empty()) opt.token_file = runtime_dir() / "web.token";
    token = new_token();
    write_token_file(opt.token_file, token);
    setup_routes();
  }

  ~Impl() {
    stop();
    std::error_code ec;
    std::filesystem::remove(opt.token_file, ec);
  }

  void stop() {
    hub.quit();
    svr.stop();
    if (subscriber.joinable()) subscriber.join();
  }

  /// The service's subscription, on its own thread: connects, subscribes, feeds the hub, and
  /// connects again after the service went away (a restart of serve does not need one of web).
  void subscribe_loop() {
    JsonWriter req;
    req.begin_object().key("cmd").value("subscribe").key("rate_hz").value(opt.stream_rate_hz);
    req.end_object();
    const std::string line = req.str() + "\n";
    bool said_down = false;
    while (!hub.quitting()) {
      int fd = -1;
      try {
        fd = connect_service(opt.socket_path, kServiceTimeout);
        if (::send(fd, line.data(), line.size(), MSG_NOSIGNAL) !=
            static_cast<ssize_t>(line.size())) {
          throw std::runtime_error("cannot send the subscription");
        }
        std::string buf;
        bool first = true;
        char chunk[8192];
        while (!hub.quitting()) {
          const ssize_t n = ::recv(fd, chunk, sizeof chunk, 0);
          if (n < 0 && errno == EINTR) continue;
          if (n <= 0)
            throw std::runtime_error(n == 0 ? "the service closed the subscription"
                                            : "the service went silent");
          buf.append(chunk, static_cast<std::size_t>(n));
          for (std::size_t nl; (nl = buf.find('\n')) != std::string::npos;) {
            std::string ev = buf.substr(0, nl);
            buf.erase(0, nl + 1);
            if (first) {
              spdlog::info("subscribed to {} at {} Hz", opt.socket_path.string(),
                           opt.stream_rate_hz);
              hub.set_hello(std::move(ev));
              first = false;
              said_down = false;
            } else if (ev.rfind("{\"event\"", 0) == 0) {
              hub.push(std::move(ev));
            }
          }
        }
      } catch (const std::exception& e) {
        if (!said_down) spdlog::warn("service subscription: {}", e.what());
        said_down = true;
        hub.set_hello(R"({"ok":false,"connected":false})");
        hub.push(R"({"event":"disconnected"})");
      }
      if (fd >= 0) ::close(fd);
      if (!hub.quitting()) std::this_thread::sleep_for(kReconnectDelay);
    }
  }

  /// The checks of every request, before its body is read and before any route: the Host, the
  /// body's size and framing, the rate; for a control request (POST) the custom header, a
  /// same-origin Origin and, but for stop, the token.
  httplib::Server::HandlerResponse check(const httplib::Request& req, httplib::Response& res) {
    using HR = httplib::Server::HandlerResponse;
    const std::string host = req.get_header_value("Host");
    if (!host_allowed(host, opt)) {
      reply(res, 421, "wrong_host",
            "Host '" + host.substr(0, 64) + "' is not this bridge's address (" + opt.host + ":" +
                std::to_string(opt.port) + ")");
      return HR::Handled;
    }
    if (req.has_header("Transfer-Encoding")) {
      reply(res, 411, "length_required", "a body must come with a Content-Length");
      return HR::Handled;
    }
    const std::string length = req.get_header_value("Content-Length");
    std::size_t n = 0;
    const auto [ptr, ec] = std::from_chars(length.data(), length.data() + length.size(), n);
    if (!length.empty() &&
        (ec != std::errc() || ptr != length.data() + length.size() || n > opt.max_body_bytes)) {
      reply(res, 413, "too_large",
            "a request body is at most " + std::to_string(opt.max_body_bytes) + " bytes");
      return HR::Handled;
    }
    const bool is_stop = req.method == "POST" && req.path == "/api/stop";
    if (!is_stop && !limit.take()) {
      reply(res, 429, "too_many", "too many requests; slow down");
      return HR::Handled;
    }
    if (req.method == "GET" || req.method == "HEAD") return HR::Unhandled;
    if (req.method != "POST") {
      reply(res, 405, "method", "only GET and POST");
      return HR::Handled;
    }
    if (req.get_header_value(kControlHeader) != "1") {
      reply(res, 403, "no_header",
            std::string("a control request needs the header ") + kControlHeader + ": 1");
      return HR::Handled;
    }
    if (req.has_header("Origin") && req.get_header_value("Origin") != "http://" + host) {
      reply(res, 403, "wrong_origin", "a control request must come from this page");
      return HR::Handled;
    }
    if (!is_stop) {
      const std::string auth = req.get_header_value("Authorization");
      constexpr std::string_view kBearer = "Bearer ";
      if (auth.rfind(kBearer, 0) != 0 ||
          !equal_constant_time(std::string_view(auth).substr(kBearer.size()), token)) {
        reply(res, 403, "no_token",
              "controls need the token (the file " + opt.token_file.string() +
                  " on the lab PC); stop needs none");
        return HR::Handled;
      }
    }
    return HR::Unhandled;
  }

  /// Sends one protocol line to the service and answers with what it said.
  void forward(const std::string& line, httplib::Response& res) {
    res.set_header("Cache-Control", "no-store");
    try {
      const std::string answer = client_request(opt.socket_path, line);
      auto parsed = parse_json(
          answer, JsonLimits{.max_depth = 16, .max_items = 1u << 20, .max_bytes = 16u << 20});
      int status = 502;
      if (const auto* v = std::get_if<JsonValue>(&parsed); v != nullptr && v->is_object()) {
        const JsonValue* ok = v->find("ok");
        const JsonValue* e = v->find("error");
        const JsonValue* code = e != nullptr ? e->find("code") : nullptr;
        if (ok != nullptr && ok->is_bool() && ok->as_bool()) {
          status = 200;
        } else if (code != nullptr && code->is_string()) {
          status = http_status_of(code->as_string());
        }
      }
      res.status = status;
      res.set_content(answer, "application/json");
    } catch (const NoDaemonError& e) {
      reply(res, 503, "no_service", e.what());
    } catch (const std::exception& e) {
      reply(res, 502, "service", e.what());
    }
  }

  void control(const char* path, std::string_view cmd, Request::Kind kind) {
    svr.Post(path, [this, cmd, kind](const httplib::Request& req, httplib::Response& res) {
      std::string why;
      const std::string line = control_line(cmd, req.body, kind, why);
      if (line.empty()) {
        reply(res, 400, "bad_request", why);
        return;
      }
      forward(line, res);
    });
  }

  void setup_routes() {
    svr.new_task_queue = [n = opt.max_streams + 8] { return new httplib::ThreadPool(n); };
    // SO_REUSEADDR only: the library's default SO_REUSEPORT would let a second bridge bind the
    // same port and take half the connections.
    svr.set_socket_options([](socket_t sock) {
      const int yes = 1;
      ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    });
    svr.set_keep_alive_timeout(2);
    svr.set_read_timeout(5, 0);
    svr.set_write_timeout(opt.write_timeout);
    svr.set_payload_max_length(opt.max_body_bytes);
    svr.set_pre_routing_handler(
        [this](const httplib::Request& req, httplib::Response& res) { return check(req, res); });
    svr.set_default_headers({{"X-Content-Type-Options", "nosniff"},
                             {"X-Frame-Options", "DENY"},
                             {"Referrer-Policy", "no-referrer"}});
    if (!svr.set_mount_point("/", opt.assets_dir.string()) ||
        !svr.set_mount_point("/chartjs", opt.chartjs_dir.string())) {
      throw std::invalid_argument("cannot serve " + opt.assets_dir.string() + " or " +
                                  opt.chartjs_dir.string());
    }
    // The run directories, read-only; the library refuses paths that climb out of them.
    const bool have_runs = !opt.runs_dir.empty() && std::filesystem::is_directory(opt.runs_dir);
    if (have_runs) {
      svr.set_file_extension_and_mimetype_mapping("csv", "text/csv");
      svr.set_file_extension_and_mimetype_mapping("yaml", "text/plain");
      svr.set_file_extension_and_mimetype_mapping("txt", "text/plain");
      (void)svr.set_mount_point("/runs", opt.runs_dir.string());
    }
    svr.Get("/api/runs", [this, have_runs](const httplib::Request&, httplib::Response& res) {
      res.set_header("Cache-Control", "no-store");
      res.set_content(have_runs ? runs_json(opt.runs_dir) : std::string(R"({"runs":[]})"),
                      "application/json");
    });
    svr.Get("/api/status", [this](const httplib::Request&, httplib::Response& res) {
      forward(R"({"cmd":"status"})", res);
    });
    svr.Get("/api/events", [this](const httplib::Request&, httplib::Response& res) {
      if (streams.fetch_add(1) >= opt.max_streams) {
        streams.fetch_sub(1);
        reply(res, 503, "too_many_streams",
              "at most " + std::to_string(opt.max_streams) + " live views at once");
        return;
      }
      res.set_header("Cache-Control", "no-store");
      auto seen = std::make_shared<std::uint64_t>(0);
      auto greeted = std::make_shared<bool>(false);
      // Exactly "text/event-stream": with a charset the library compresses the stream, which
      // then delivers nothing until it ends.
      res.set_chunked_content_provider(
          "text/event-stream",
          [this, seen, greeted](std::size_t, httplib::DataSink& sink) {
            std::string out;
            if (!*greeted) {
              *seen = hub.seq();
              out = "event: hello\ndata: " + hub.hello() + "\n\n";
              *greeted = true;
            } else {
              std::vector<std::string> events;
              if (hub.wait_after(*seen, events, kPingPeriod)) {
                for (const std::string& e : events) out += "data: " + e + "\n\n";
              } else if (hub.quitting()) {
                return false;
              } else {
                out = ": ping\n\n";
              }
            }
            return sink.write(out.data(), out.size());
          },
          [this](bool) { streams.fetch_sub(1); });
    });
    control("/api/run", "run", Request::Kind::kRun);
    control("/api/setpoint", "setpoint", Request::Kind::kSetpoint);
    control("/api/identify", "identify", Request::Kind::kIdentify);
    svr.Post("/api/stop", [this](const httplib::Request&, httplib::Response& res) {
      forward(R"({"cmd":"stop"})", res);
    });
  }

  int serve() {
    if (!svr.bind_to_port(opt.host, opt.port)) {
      throw std::invalid_argument("--listen " + opt.host + ":" + std::to_string(opt.port) +
                                  ": cannot bind (in use, or not an address of this machine)");
    }
    subscriber = std::thread([this] { subscribe_loop(); });
    spdlog::info("flexctl web on http://{}:{}/ for {} (token in {})", opt.host, opt.port,
                 opt.socket_path.string(), opt.token_file.string());
    svr.listen_after_bind();
    stop();
    return 0;
  }

  WebOptions opt;
  std::string token;
  RateLimit limit;
  EventHub hub;
  std::atomic<std::size_t> streams{0};
  httplib::Server svr;
  std::thread subscriber;
};

WebBridge::WebBridge(WebOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}
WebBridge::~WebBridge() = default;
int WebBridge::serve() { return impl_->serve(); }
void WebBridge::shutdown() noexcept {
  impl_->hub.quit();
  impl_->svr.stop();
}
const std::string& WebBridge::token() const noexcept { return impl_->token; }

}  // namespace flexctl::app
