#include "flexctl/app/service.hpp"

#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <variant>

#include "flexctl/app/client.hpp"
#include "flexctl/app/service_protocol.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"

namespace flexctl::app {
namespace {

// Guard against a hung server in a broken build; not a timing assertion.
constexpr auto kHangGuard = std::chrono::seconds(20);

template <class Pred>
bool eventually(Pred pred) {
  const auto end = std::chrono::steady_clock::now() + kHangGuard;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

const Request& as_request(const ParseResult& r) {
  if (const auto* e = std::get_if<std::string>(&r)) {
    throw std::runtime_error("parse refused: " + *e);
  }
  return std::get<Request>(r);
}

std::string as_error(const ParseResult& r) {
  if (const auto* e = std::get_if<std::string>(&r)) return *e;
  return "<accepted>";
}

// --- protocol ---------------------------------------------------------------------------------

TEST(ParseRequest, AcceptsTheCommands) {
  EXPECT_EQ(as_request(parse_request("status")).kind, Request::Kind::kStatus);
  EXPECT_FALSE(as_request(parse_request("status")).text);
  EXPECT_TRUE(as_request(parse_request("status text")).text);
  EXPECT_EQ(as_request(parse_request("stop\r")).kind, Request::Kind::kStop);
  EXPECT_EQ(as_request(parse_request("identify")).kind, Request::Kind::kIdentify);

  const Request r = as_request(parse_request("  run\tMIMO  30.5 12 "));
  EXPECT_EQ(r.kind, Request::Kind::kRun);
  EXPECT_EQ(r.scheme, mpc::SchemeKind::kMIMO);
  EXPECT_EQ(r.setpoint_deg, 30.5);
  EXPECT_EQ(r.duration_s, 12.0);

  const Request bare = as_request(parse_request("run NC"));
  EXPECT_EQ(bare.scheme, mpc::SchemeKind::kNC);
  EXPECT_FALSE(bare.setpoint_deg.has_value());
  EXPECT_FALSE(bare.duration_s.has_value());
  EXPECT_EQ(as_request(parse_request("run MP -20")).setpoint_deg, -20.0);
}

TEST(ParseRequest, RefusesMalformedLines) {
  EXPECT_EQ(as_error(parse_request("")), "empty request");
  EXPECT_EQ(as_error(parse_request(" \t ")), "empty request");
  EXPECT_TRUE(contains(as_error(parse_request("reboot")), "unknown command 'reboot'"));
  EXPECT_TRUE(contains(as_error(parse_request("STATUS")), "unknown command"));
  EXPECT_TRUE(contains(as_error(parse_request("run")), "usage: run"));
  EXPECT_TRUE(contains(as_error(parse_request("run XX")), "unknown scheme 'XX'"));
  EXPECT_TRUE(contains(as_error(parse_request("run MP 1 2 3")), "usage: run"));
  EXPECT_TRUE(contains(as_error(parse_request("run MP 45x")), "not a number"));
  EXPECT_TRUE(contains(as_error(parse_request("run MP nan")), "not a number"));
  EXPECT_TRUE(contains(as_error(parse_request("run MP inf")), "not a number"));
  EXPECT_TRUE(contains(as_error(parse_request("run MP 1e999")), "not a number"));
  EXPECT_TRUE(contains(as_error(parse_request("run MP 45 -1")), ">= 0"));
  EXPECT_TRUE(contains(as_error(parse_request("stop now")), "takes no arguments"));
  EXPECT_TRUE(contains(as_error(parse_request("status json")), "takes no arguments"));
}

TEST(ParseRequest, RefusesOversizedAndBinaryLines) {
  const std::string longest = "status" + std::string(kMaxRequestBytes - 6, ' ');
  EXPECT_EQ(as_request(parse_request(longest)).kind, Request::Kind::kStatus);
  EXPECT_TRUE(contains(as_error(parse_request(longest + " ")), "longer than 256 bytes"));

  EXPECT_EQ(as_error(parse_request(std::string("sta\0tus", 7))), "request contains control bytes");
  EXPECT_EQ(as_error(parse_request("status\x1b[2J")), "request contains control bytes");
  EXPECT_EQ(as_error(parse_request("\xff\xfe")), "request is not valid UTF-8");
  EXPECT_EQ(as_error(parse_request("st\xc3")), "request is not valid UTF-8");        // truncated
  EXPECT_EQ(as_error(parse_request("\xc0\xaf")), "request is not valid UTF-8");      // overlong
  EXPECT_EQ(as_error(parse_request("\xed\xa0\x80")), "request is not valid UTF-8");  // surrogate
  // Well-formed UTF-8 passes the encoding check and fails as an unknown command.
  EXPECT_TRUE(contains(as_error(parse_request("\xc3\xa9tat")), "unknown command"));
}

// --- watchdog rule -----------------------------------------------------------------------------

TEST(WatchdogRule, IdleAlwaysPingsActiveOnlyWhenTheHeartbeatAdvanced) {
  WatchdogRule rule;
  EXPECT_TRUE(rule.should_ping(false, 0));
  EXPECT_TRUE(rule.should_ping(false, 0));
  rule.run_started();
  EXPECT_FALSE(rule.should_ping(true, 0));  // no sample completed yet
  EXPECT_TRUE(rule.should_ping(true, 5));
  EXPECT_TRUE(rule.should_ping(true, 9));
  EXPECT_FALSE(rule.should_ping(true, 9));  // stuck loop: no ping
  EXPECT_FALSE(rule.should_ping(true, 9));
  EXPECT_TRUE(rule.should_ping(true, 10));  // advancing again
  EXPECT_TRUE(rule.should_ping(false, 10));
  rule.run_started();  // a new run's heartbeat counts from 0 again
  EXPECT_FALSE(rule.should_ping(true, 0));
  EXPECT_TRUE(rule.should_ping(true, 1));
}

// --- server ------------------------------------------------------------------------------------

/// A raw connection: writes bytes, reads answer lines with a hang guard.
class Conn {
 public:
  explicit Conn(const std::filesystem::path& path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path.c_str(), sizeof(addr.sun_path) - 1);
    if (::connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      throw std::runtime_error("connect " + path.string() + ": " + std::strerror(errno));
    }
  }
  ~Conn() { ::close(fd_); }
  Conn(const Conn&) = delete;
  Conn& operator=(const Conn&) = delete;

  void send(const std::string& bytes) {
    ASSERT_EQ(::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL),
              static_cast<ssize_t>(bytes.size()));
  }
  /// The next line, or nullopt when the server closed the connection.
  std::optional<std::string> line() {
    for (;;) {
      const std::size_t nl = buf_.find('\n');
      if (nl != std::string::npos) {
        std::string l = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return l;
      }
      pollfd p{fd_, POLLIN, 0};
      const int ms = static_cast<int>(std::chrono::milliseconds(kHangGuard).count());
      if (::poll(&p, 1, ms) != 1) throw std::runtime_error("no answer from the server");
      char b[4096];
      const ssize_t n = ::recv(fd_, b, sizeof b, 0);
      if (n <= 0) return std::nullopt;
      buf_.append(b, static_cast<std::size_t>(n));
    }
  }
  std::string ask(const std::string& request) {
    send(request + "\n");
    const auto l = line();
    if (!l) throw std::runtime_error("connection closed on '" + request + "'");
    return *l;
  }

 private:
  int fd_ = -1;
  std::string buf_;
};

/// A temporary directory, removed at the end.
class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/flexctl-service-test-XXXXXX";
    if (::mkdtemp(tmpl) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

config::Config sim_config() {
  config::LoadRequest req;
  req.preset = "lab-rig";
  req.overrides = {"daq.backend=sim", "loop.realtime=best_effort"};
  return config::load(req);
}

ServiceOptions test_options(const TempDir& dir) {
  ServiceOptions o;
  o.socket_path = dir.path() / "flexctl.sock";
  o.out_dir = dir.path() / "runs";
  o.mode =
      runtime::LoopMode::kRealTime;  // 1 s of MP really takes 1 s, so "running" can be observed
  o.lock_memory = false;
  o.hold_dma_latency = false;
  o.handle_signals = false;
  o.partial_line_timeout = std::chrono::milliseconds(200);
  return o;
}

/// A server on its own thread, shut down and joined at the end.
class RunningServer {
 public:
  RunningServer(const config::Config& cfg, const ServiceOptions& opt)
      : server_(cfg, opt), thread_([this] { rc_ = server_.serve(); }) {}
  ~RunningServer() {
    server_.shutdown();
    thread_.join();
  }
  RunningServer(const RunningServer&) = delete;
  RunningServer& operator=(const RunningServer&) = delete;
  [[nodiscard]] int rc() const { return rc_; }

 private:
  Server server_;
  int rc_ = -1;
  std::thread thread_;
};

/// The unsigned number after `"key":` in a JSON text (first occurrence after `from`).
std::optional<unsigned long long> json_uint(const std::string& json, const std::string& key,
                                            const std::string& from = {}) {
  const std::size_t start = from.empty() ? 0 : json.find(from);
  if (start == std::string::npos) return std::nullopt;
  const std::size_t k = json.find("\"" + key + "\":", start);
  if (k == std::string::npos) return std::nullopt;
  return std::strtoull(json.c_str() + k + key.size() + 3, nullptr, 10);
}

TEST(Server, RunStatusStopAndRefusedSecondRun) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  RunningServer server(sim_config(), opt);

  struct stat st {};
  ASSERT_EQ(::stat(opt.socket_path.c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777u, 0660u);

  Conn c(opt.socket_path);
  const std::string idle = c.ask("status");
  EXPECT_TRUE(contains(idle, "\"state\":\"idle\"")) << idle;
  EXPECT_TRUE(contains(idle, "\"last_fault\":null")) << idle;
  EXPECT_FALSE(contains(idle, "\"live\"")) << idle;
  EXPECT_EQ(c.ask("stop"), "ok idle");

  EXPECT_EQ(c.ask("run MP 30 1"), "ok running MP setpoint 30 deg duration 1 s");
  const std::string running = c.ask("status");
  EXPECT_TRUE(contains(running, "\"state\":\"running\"")) << running;
  EXPECT_TRUE(contains(running, "\"scheme\":\"MP\"")) << running;
  EXPECT_TRUE(contains(running, "\"setpoint_deg\":30")) << running;
  EXPECT_TRUE(contains(running, "\"live\":{")) << running;
  EXPECT_TRUE(contains(c.ask("status text"), "ok running (sim): MP to 30 deg"));

  // One run at a time, from this client or another.
  EXPECT_TRUE(contains(c.ask("run NC"), "error a run is active (MP)"));
  {
    Conn other(opt.socket_path);
    EXPECT_TRUE(contains(other.ask("run PC 10 1"), "error a run is active (MP)"));
  }
  // The loop does advance while running.
  ASSERT_TRUE(eventually([&] { return json_uint(c.ask("status"), "cycles").value_or(0) >= 3; }));

  EXPECT_EQ(c.ask("stop"), "ok stopping");
  std::string after;
  ASSERT_TRUE(eventually([&] {
    after = c.ask("status");
    return !contains(after, "\"state\":\"running\"");
  }));
  EXPECT_TRUE(contains(after, "\"state\":\"idle\"")) << after;
  EXPECT_TRUE(contains(after, "\"last_run\":{\"scheme\":\"MP\",\"setpoint_deg\":30")) << after;
  EXPECT_TRUE(contains(after, "\"exit\":\"stop_requested\"")) << after;
  EXPECT_GE(json_uint(after, "cycles", "\"last_run\"").value_or(0), 3u) << after;
  EXPECT_TRUE(contains(after, "telemetry.csv")) << after;
  EXPECT_TRUE(contains(c.ask("status text"), "last run MP:"));

  // identify is a run like the others: started, refused while active, stopped.
  EXPECT_TRUE(contains(c.ask("identify"), "ok identifying")) << "identify";
  EXPECT_TRUE(contains(c.ask("run NC"), "error a run is active (identify)"));
  EXPECT_EQ(c.ask("stop"), "ok stopping");
  ASSERT_TRUE(eventually([&] { return contains(c.ask("status"), "\"state\":\"idle\""); }));
  EXPECT_FALSE(contains(c.ask("status"), "\"model\":"));  // stopped: no model
}

TEST(Server, IdentifyWritesAModelFileIntoTheRunDirectory) {
  TempDir dir;
  ServiceOptions opt = test_options(dir);
  opt.mode = runtime::LoopMode::kStepped;  // the whole plan (~390 s) in a fraction of a second
  RunningServer server(sim_config(), opt);
  Conn c(opt.socket_path);
  const std::string started = c.ask("identify");
  ASSERT_TRUE(contains(started, "ok identifying")) << started;
  std::string after;
  ASSERT_TRUE(eventually([&] {
    after = c.ask("status");
    return contains(after, "\"state\":\"idle\"");
  }));
  EXPECT_TRUE(contains(after, "\"last_run\":{\"scheme\":\"identify\"")) << after;
  EXPECT_TRUE(contains(after, "\"exit\":\"duration_elapsed\"")) << after;
  EXPECT_TRUE(contains(after, "\"last_fault\":null")) << after;
  const std::size_t k = after.find("\"model\":\"");
  ASSERT_NE(k, std::string::npos) << after;
  const std::size_t begin = k + 9;
  const std::string model = after.substr(begin, after.find('"', begin) - begin);
  EXPECT_TRUE(std::filesystem::is_regular_file(model)) << model;
  const config::Config cfg = sim_config();
  const hal::BeamModel plant(cfg.plant);
  EXPECT_NO_THROW((void)step_models_for(cfg, plant, model, false));
}

TEST(Server, RunEndsByDurationAndRefusesBadSetpoints) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  RunningServer server(sim_config(), opt);
  Conn c(opt.socket_path);

  // lab-rig: supervisor.theta_limit_deg = 120.
  EXPECT_TRUE(contains(c.ask("run MP 150 1"), "error |setpoint_deg| 150 must be <"));
  EXPECT_TRUE(contains(c.ask("status"), "\"state\":\"idle\""));

  ASSERT_EQ(c.ask("run NC 10 0.2"), "ok running NC setpoint 10 deg duration 0.2 s");
  std::string s;
  ASSERT_TRUE(eventually([&] {
    s = c.ask("status");
    return !contains(s, "\"state\":\"running\"");
  }));
  EXPECT_TRUE(contains(s, "\"exit\":\"duration_elapsed\"")) << s;
  // Ts = 10 ms on lab-rig: 0.2 s is 20 samples.
  EXPECT_EQ(json_uint(s, "cycles", "\"last_run\"").value_or(0), 20u) << s;
  bool csv = false;
  for (const auto& e : std::filesystem::recursive_directory_iterator(opt.out_dir)) {
    csv = csv || e.path().filename() == "telemetry.csv";
  }
  EXPECT_TRUE(csv);
}

TEST(Server, GarbageIsAnsweredAndTheServerKeepsServing) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  RunningServer server(sim_config(), opt);
  {
    Conn c(opt.socket_path);
    EXPECT_EQ(c.ask(""), "error empty request");
    EXPECT_TRUE(contains(c.ask("fly away"), "error unknown command 'fly'"));
    EXPECT_EQ(c.ask("\xff\xfe\xfd"), "error request is not valid UTF-8");
    EXPECT_EQ(c.ask(std::string("st\0atus", 7)), "error request contains control bytes");
    EXPECT_TRUE(contains(c.ask("run MP abc"), "error setpoint_deg 'abc' is not a number"));
    // Over-long, in pieces: one error as soon as the limit is passed, the rest of the line dropped.
    c.send(std::string(200, 'x'));
    c.send(std::string(5000, 'y'));
    EXPECT_EQ(c.line(), "error request longer than 256 bytes");
    c.send("zzz\n");
    // Still usable after all of it.
    EXPECT_TRUE(contains(c.ask("status"), "\"state\":\"idle\""));
    // Several requests in one write: one answer each, in order.
    c.send("stop\nstatus text\n");
    EXPECT_EQ(c.line(), "ok idle");
    EXPECT_EQ(c.line(), "ok idle (sim)");
  }
  // A client that sends half a line and stalls is dropped; others are served meanwhile.
  Conn stalled(opt.socket_path);
  stalled.send("sta");
  Conn next(opt.socket_path);
  EXPECT_TRUE(contains(next.ask("status"), "\"state\":\"idle\""));
  EXPECT_EQ(stalled.line(), std::nullopt);
  EXPECT_TRUE(contains(next.ask("status"), "\"state\":\"idle\""));
}

TEST(Server, LimitsClientsAndHoldsTheLock) {
  TempDir dir;
  ServiceOptions opt = test_options(dir);
  opt.max_clients = 2;
  RunningServer server(sim_config(), opt);
  Conn a(opt.socket_path);
  Conn b(opt.socket_path);
  EXPECT_TRUE(contains(a.ask("status"), "idle"));
  EXPECT_TRUE(contains(b.ask("status"), "idle"));
  Conn third(opt.socket_path);
  EXPECT_EQ(third.line(), "error too many clients (max 2)");
  EXPECT_EQ(third.line(), std::nullopt);

  ServiceOptions second = opt;
  second.socket_path = dir.path() / "other.sock";
  second.lock_path = dir.path() / "flexctl.lock";  // the first server's default lock
  try {
    Server s(sim_config(), second);
    FAIL() << "a second server took the lock";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(contains(e.what(), "another flexctl serve holds")) << e.what();
  }
  EXPECT_TRUE(contains(a.ask("status"), "idle"));
}

TEST(Client, TalksToTheServerAndSaysWhenNoneListens) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  EXPECT_THROW((void)client_request(opt.socket_path, "status"), NoDaemonError);
  {
    RunningServer server(sim_config(), opt);
    EXPECT_TRUE(contains(client_request(opt.socket_path, "status"), "\"state\":\"idle\""));
    const std::string cli = std::string(FLEXCTL_BINARY) + " status --socket " +
                            opt.socket_path.string() + " >/dev/null 2>&1";
    EXPECT_EQ(WEXITSTATUS(std::system(cli.c_str())), 0);
    const std::string stop = std::string(FLEXCTL_BINARY) + " stop --socket " +
                             opt.socket_path.string() + " >/dev/null 2>&1";
    EXPECT_EQ(WEXITSTATUS(std::system(stop.c_str())), 0);
  }
  // The server removed its socket on the way out: the CLI exits 2.
  const std::string cli = std::string(FLEXCTL_BINARY) + " status --socket " +
                          opt.socket_path.string() + " >/dev/null 2>&1";
  EXPECT_EQ(WEXITSTATUS(std::system(cli.c_str())), 2);
}

/// A datagram socket standing in for systemd's NOTIFY_SOCKET.
class FakeNotifySocket {
 public:
  explicit FakeNotifySocket(const std::filesystem::path& path) : path_(path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path.c_str(), sizeof(addr.sun_path) - 1);
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      throw std::runtime_error("bind notify socket failed");
    }
    ::setenv("NOTIFY_SOCKET", path.c_str(), 1);
  }
  ~FakeNotifySocket() {
    ::unsetenv("NOTIFY_SOCKET");
    ::close(fd_);
  }
  FakeNotifySocket(const FakeNotifySocket&) = delete;
  FakeNotifySocket& operator=(const FakeNotifySocket&) = delete;

  /// Reads datagrams until one contains `text`; false if none did before the hang guard.
  bool wait_for(const std::string& text) {
    const auto end = std::chrono::steady_clock::now() + kHangGuard;
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) != 1) continue;
      char b[1024];
      const ssize_t n = ::recv(fd_, b, sizeof b, 0);
      if (n > 0 && contains(std::string(b, static_cast<std::size_t>(n)), text)) return true;
    }
    return false;
  }
  /// Drops what is queued.
  void drain() {
    char b[1024];
    while (::recv(fd_, b, sizeof b, MSG_DONTWAIT) > 0) {
    }
  }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

TEST(Server, NotifiesReadyAndPingsTheWatchdog) {
  TempDir dir;
  FakeNotifySocket notify(dir.path() / "notify.sock");
  // 200 ms watchdog: the server pings every 100 ms.
  ::setenv("WATCHDOG_USEC", "200000", 1);
  ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  {
    const ServiceOptions opt = test_options(dir);
    RunningServer server(sim_config(), opt);
    EXPECT_TRUE(notify.wait_for("READY=1"));
    EXPECT_TRUE(notify.wait_for("WATCHDOG=1"));  // idle
    Conn c(opt.socket_path);
    ASSERT_TRUE(contains(c.ask("run MP 20 0"), "ok running"));
    EXPECT_TRUE(notify.wait_for("STATUS=running MP"));
    notify.drain();
    EXPECT_TRUE(notify.wait_for("WATCHDOG=1"));  // running, heartbeat advancing
    EXPECT_EQ(c.ask("stop"), "ok stopping");
    EXPECT_TRUE(notify.wait_for("STATUS=idle, last run MP stop_requested"));
  }
  EXPECT_TRUE(notify.wait_for("STOPPING=1"));
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
}

}  // namespace
}  // namespace flexctl::app
