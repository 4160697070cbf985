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
#include <fstream>
#include <iterator>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <variant>

#include "flexctl/app/client.hpp"
#include "flexctl/app/json_reader.hpp"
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

const Request& as_request(const std::variant<Request, ProtocolError>& r) {
  if (const auto* e = std::get_if<ProtocolError>(&r)) {
    throw std::runtime_error("refused: " + e->message);
  }
  return std::get<Request>(r);
}

std::string as_error(const std::variant<Request, ProtocolError>& r) {
  if (const auto* e = std::get_if<ProtocolError>(&r)) return e->message;
  return "<accepted>";
}

/// An answer line parsed; the test fails on one that is not JSON.
JsonValue json(const std::string& line) {
  auto v = parse_json(line, JsonLimits{.max_depth = 16, .max_items = 100000, .max_bytes = 1 << 22});
  if (const auto* e = std::get_if<std::string>(&v)) throw std::runtime_error(*e + ": " + line);
  return std::get<JsonValue>(v);
}

/// The member at `path` ("last_run.loop.cycles") of an answer, or nullptr.
const JsonValue* at(const JsonValue& v, const std::string& path) {
  const JsonValue* cur = &v;
  std::size_t start = 0;
  while (cur != nullptr && start <= path.size()) {
    const std::size_t dot = path.find('.', start);
    cur = cur->find(path.substr(start, dot - start));
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  return cur;
}

std::string str_at(const JsonValue& v, const std::string& path) {
  const JsonValue* m = at(v, path);
  return m != nullptr && m->is_string() ? m->as_string() : "<missing " + path + ">";
}

double num_at(const JsonValue& v, const std::string& path) {
  const JsonValue* m = at(v, path);
  return m != nullptr && m->is_number() ? m->as_number() : -1.0;
}

std::string error_code(const std::string& answer) { return str_at(json(answer), "error.code"); }

// --- protocol ---------------------------------------------------------------------------------

TEST(ParseRequest, AcceptsTheCommands) {
  EXPECT_EQ(as_request(parse_request(R"({"cmd":"status"})")).kind, Request::Kind::kStatus);
  EXPECT_FALSE(as_request(parse_request(R"({"cmd":"status"})")).text);
  EXPECT_TRUE(as_request(parse_request(R"({"cmd":"status","text":true})")).text);
  EXPECT_EQ(as_request(parse_request("{\"cmd\":\"stop\"}\r")).kind, Request::Kind::kStop);
  EXPECT_EQ(as_request(parse_request(R"({"cmd":"identify"})")).kind, Request::Kind::kIdentify);
  EXPECT_EQ(as_request(parse_request(R"({"cmd":"hello"})")).kind, Request::Kind::kHello);

  const Request r = as_request(parse_request(
      R"( { "cmd" : "run", "scheme":"MIMO", "setpoint_deg":30.5, "duration_s":12,
            "model":"latest", "force":true } )"));
  EXPECT_EQ(r.kind, Request::Kind::kRun);
  EXPECT_EQ(r.scheme, mpc::SchemeKind::kMIMO);
  EXPECT_EQ(r.setpoint_deg, 30.5);
  EXPECT_EQ(r.duration_s, 12.0);
  EXPECT_EQ(r.model, "latest");
  EXPECT_TRUE(r.force);

  const Request bare = as_request(parse_request(R"({"cmd":"run","scheme":"NC"})"));
  EXPECT_EQ(bare.scheme, mpc::SchemeKind::kNC);
  EXPECT_FALSE(bare.setpoint_deg.has_value());
  EXPECT_EQ(bare.duration_s, 0.0);
  EXPECT_TRUE(bare.model.empty());
  EXPECT_FALSE(bare.force);
  const Request sp = as_request(parse_request(R"({"cmd":"setpoint","deg":-20})"));
  EXPECT_EQ(sp.kind, Request::Kind::kSetpoint);
  EXPECT_EQ(sp.setpoint_deg, -20.0);
}

TEST(ParseRequest, RefusesMalformedRequestsNamingWhatIsWrong) {
  EXPECT_EQ(as_error(parse_request("")), "empty request");
  EXPECT_EQ(as_error(parse_request(" \t ")), "empty request");
  EXPECT_TRUE(contains(as_error(parse_request("status")), "not JSON"));  // the old word commands
  EXPECT_TRUE(contains(as_error(parse_request("[1,2]")), "a request is a JSON object"));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"scheme":"MP"})")), "no \"cmd\""));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":7})")), "cmd must be a string"));
  EXPECT_TRUE(
      contains(as_error(parse_request(R"({"cmd":"reboot"})")), "unknown command \"reboot\""));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"run"})")), "run needs a \"scheme\""));
  EXPECT_TRUE(
      contains(as_error(parse_request(R"({"cmd":"run","scheme":"XX"})")), "unknown scheme \"XX\""));
  EXPECT_TRUE(
      contains(as_error(parse_request(R"({"cmd":"run","scheme":"MP","setpoint_deg":"45"})")),
               "setpoint_deg must be a number, not string"));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"run","scheme":"MP","duration_s":-1})")),
                       "duration_s must be >= 0"));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"run","scheme":"MP","duration_s":1e999})")),
                       "number out of range"));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"stop","now":true})")),
                       "stop has no member \"now\""));
  EXPECT_TRUE(
      contains(as_error(parse_request(R"({"cmd":"stop","cmd":"run"})")), "duplicate member"));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"setpoint"})")), "setpoint needs \"deg\""));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"status","text":1})")),
                       "text must be true or false"));
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"status",})")), "not JSON"));
}

TEST(ParseRequest, RefusesOversizedAndBinaryLines) {
  const std::string base = R"({"cmd":"status"})";
  const std::string longest = base + std::string(kMaxRequestBytes - base.size(), ' ');
  EXPECT_EQ(as_request(parse_request(longest)).kind, Request::Kind::kStatus);
  EXPECT_TRUE(contains(as_error(parse_request(longest + " ")), "longer than 1024 bytes"));
  EXPECT_TRUE(contains(as_error(parse_request(std::string("{\"cmd\":\"sta\0tus\"}", 17))),
                       "control character"));
  EXPECT_TRUE(contains(as_error(parse_request("\xff\xfe")), "not valid UTF-8"));
  EXPECT_TRUE(contains(as_error(parse_request("{\"cmd\":\"st\xc3\"}")), "not valid UTF-8"));
  EXPECT_TRUE(contains(as_error(parse_request("{\"cmd\":\"\xed\xa0\x80\"}")), "not valid UTF-8"));
  // Well-formed UTF-8 passes the encoding check and fails as an unknown command.
  EXPECT_TRUE(contains(as_error(parse_request("{\"cmd\":\"\xc3\xa9tat\"}")), "unknown command"));
  // Nesting is bounded: a request is a flat object.
  EXPECT_TRUE(contains(as_error(parse_request(R"({"cmd":"stop","x":[[[]]]})")), "nested deeper"));
}

TEST(ParseRequest, ErrorAnswersAreObjectsWithACodeAndAMessage) {
  const JsonValue v = json(error_answer({ErrorCode::kBusy, "a run is \"active\""}));
  EXPECT_FALSE(at(v, "ok")->as_bool());
  EXPECT_EQ(str_at(v, "error.code"), "busy");
  EXPECT_EQ(str_at(v, "error.message"), "a run is \"active\"");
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
  o.state_dir = dir.path() / "state";
  o.mode =
      runtime::LoopMode::kRealTime;  // 1 s of MP really takes 1 s, so "running" can be observed
  o.lock_memory = false;
  o.hold_dma_latency = false;
  o.handle_signals = false;
  o.socket.line_deadline = std::chrono::milliseconds(200);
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

TEST(Server, RunStatusStopAndRefusedSecondRun) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  RunningServer server(sim_config(), opt);

  struct stat st {};
  ASSERT_EQ(::stat(opt.socket_path.c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777u, 0660u);

  Conn c(opt.socket_path);
  const JsonValue hello = json(c.ask(R"({"cmd":"hello"})"));
  EXPECT_EQ(num_at(hello, "protocol"), 1.0);
  EXPECT_TRUE(contains(str_at(hello, "server"), "flexctl"));
  const JsonValue idle = json(c.ask(R"({"cmd":"status"})"));
  EXPECT_EQ(str_at(idle, "state"), "idle");
  EXPECT_EQ(num_at(idle, "protocol"), 1.0);
  EXPECT_TRUE(at(idle, "last_fault")->is_null());
  EXPECT_EQ(at(idle, "job"), nullptr);
  EXPECT_FALSE(at(json(c.ask(R"({"cmd":"stop"})")), "stopping")->as_bool());

  const JsonValue started =
      json(c.ask(R"({"cmd":"run","scheme":"MP","setpoint_deg":30,"duration_s":1})"));
  ASSERT_TRUE(at(started, "ok")->as_bool()) << c.ask(R"({"cmd":"status"})");
  EXPECT_EQ(str_at(started, "state"), "running");
  EXPECT_EQ(str_at(started, "job.scheme"), "MP");
  EXPECT_EQ(num_at(started, "job.setpoint_deg"), 30.0);
  EXPECT_EQ(str_at(started, "job.model"), "exact");
  const std::string run_dir = str_at(started, "job.run_dir");
  EXPECT_TRUE(std::filesystem::is_directory(run_dir)) << run_dir;
  EXPECT_EQ(std::filesystem::path(run_dir).parent_path(), opt.state_dir / "runs");
  const JsonValue running = json(c.ask(R"({"cmd":"status","text":true})"));
  EXPECT_EQ(str_at(running, "state"), "running");
  EXPECT_EQ(str_at(running, "job.scheme"), "MP");
  EXPECT_NE(at(running, "job.progress.elapsed_s"), nullptr);
  EXPECT_NE(at(running, "job.progress.remaining_s"), nullptr);
  EXPECT_TRUE(contains(str_at(running, "text"), "ok running (sim): MP to 30 deg"));

  // One run at a time, from this client or another.
  EXPECT_EQ(error_code(c.ask(R"({"cmd":"run","scheme":"NC"})")), "busy");
  {
    Conn other(opt.socket_path);
    const std::string busy = other.ask(R"({"cmd":"run","scheme":"PC"})");
    EXPECT_EQ(error_code(busy), "busy");
    EXPECT_TRUE(contains(busy, "a run is active (MP)")) << busy;
  }
  // The loop does advance while running.
  ASSERT_TRUE(eventually(
      [&] { return num_at(json(c.ask(R"({"cmd":"status"})")), "job.progress.cycles") >= 3; }));

  EXPECT_TRUE(at(json(c.ask(R"({"cmd":"stop"})")), "stopping")->as_bool());
  JsonValue after;
  ASSERT_TRUE(eventually([&] {
    after = json(c.ask(R"({"cmd":"status","text":true})"));
    return str_at(after, "state") == "idle";
  }));
  EXPECT_EQ(str_at(after, "last_run.scheme"), "MP");
  EXPECT_EQ(num_at(after, "last_run.setpoint_deg"), 30.0);
  EXPECT_EQ(str_at(after, "last_run.exit"), "stop_requested");
  EXPECT_GE(num_at(after, "last_run.loop.cycles"), 3.0);
  EXPECT_TRUE(contains(str_at(after, "last_run.report.telemetry"), "telemetry.csv"));
  EXPECT_EQ(str_at(after, "last_run.report.run_dir"), run_dir);
  EXPECT_TRUE(contains(str_at(after, "text"), "last run MP:"));

  // identify is a job like the others: started, refused while active, stopped.
  const JsonValue id = json(c.ask(R"({"cmd":"identify"})"));
  ASSERT_TRUE(at(id, "ok")->as_bool());
  EXPECT_EQ(str_at(id, "job.kind"), "identify");
  EXPECT_EQ(error_code(c.ask(R"({"cmd":"run","scheme":"NC"})")), "busy");
  EXPECT_EQ(error_code(c.ask(R"({"cmd":"setpoint","deg":10})")), "refused");
  EXPECT_TRUE(at(json(c.ask(R"({"cmd":"stop"})")), "stopping")->as_bool());
  ASSERT_TRUE(
      eventually([&] { return str_at(json(c.ask(R"({"cmd":"status"})")), "state") == "idle"; }));
  EXPECT_FALSE(at(json(c.ask(R"({"cmd":"status"})")), "last_run.model_written")->as_bool());
  EXPECT_EQ(error_code(c.ask(R"({"cmd":"setpoint","deg":10})")), "not_running");
}

TEST(Server, IdentifyWritesAModelIntoTheStateDirectoryAndRunUsesTheLatest) {
  TempDir dir;
  ServiceOptions opt = test_options(dir);
  opt.mode = runtime::LoopMode::kStepped;  // the whole plan (~390 s) in a fraction of a second
  RunningServer server(sim_config(), opt);
  Conn c(opt.socket_path);
  EXPECT_EQ(error_code(c.ask(R"({"cmd":"run","scheme":"MP","model":"latest"})")), "refused");
  const JsonValue started = json(c.ask(R"({"cmd":"identify"})"));
  ASSERT_TRUE(at(started, "ok")->as_bool());
  JsonValue after;
  ASSERT_TRUE(eventually([&] {
    after = json(c.ask(R"({"cmd":"status"})"));
    return str_at(after, "state") == "idle" && at(after, "last_run") != nullptr;
  }));
  EXPECT_EQ(str_at(after, "last_run.scheme"), "identify");
  EXPECT_EQ(str_at(after, "last_run.exit"), "duration_elapsed");
  EXPECT_TRUE(at(after, "last_fault")->is_null());
  EXPECT_TRUE(at(after, "last_run.model_written")->as_bool());
  const std::string model = str_at(after, "last_run.model_path");
  EXPECT_EQ(std::filesystem::path(model).parent_path(), opt.state_dir / "models");
  EXPECT_TRUE(std::filesystem::is_regular_file(model)) << model;
  EXPECT_EQ(str_at(after, "last_run.report.identify.model"), model);
  const config::Config cfg = sim_config();
  const hal::BeamModel plant(cfg.plant);
  EXPECT_NO_THROW((void)step_models_for(cfg, plant, model));

  // `latest` is that model; the run's answer and its run.json say so.
  const JsonValue run =
      json(c.ask(R"({"cmd":"run","scheme":"NC","model":"latest","duration_s":0.5})"));
  ASSERT_TRUE(at(run, "ok")->as_bool()) << str_at(run, "error.message");
  EXPECT_EQ(str_at(run, "job.model"), model);
  ASSERT_TRUE(eventually([&] {
    return num_at(json(c.ask(R"({"cmd":"status"})")), "last_run.id") == num_at(run, "job.id");
  }));
  std::ifstream manifest(std::filesystem::path(str_at(run, "job.run_dir")) / "run.json");
  const std::string m((std::istreambuf_iterator<char>(manifest)), std::istreambuf_iterator<char>());
  EXPECT_TRUE(contains(m, "\"model\":\"" + model + "\"")) << m;
  EXPECT_TRUE(contains(m, "fnv1a64:")) << m;
}

TEST(Server, RunEndsByDurationAndRefusesBadSetpoints) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  RunningServer server(sim_config(), opt);
  Conn c(opt.socket_path);

  // lab-rig: supervisor.theta_limit_deg = 120.
  const std::string far = c.ask(R"({"cmd":"run","scheme":"MP","setpoint_deg":150,"duration_s":1})");
  EXPECT_EQ(error_code(far), "refused");
  EXPECT_TRUE(contains(far, "|setpoint_deg| 150 must be <")) << far;
  EXPECT_EQ(str_at(json(c.ask(R"({"cmd":"status"})")), "state"), "idle");

  const JsonValue ok =
      json(c.ask(R"({"cmd":"run","scheme":"NC","setpoint_deg":10,"duration_s":0.2})"));
  ASSERT_TRUE(at(ok, "ok")->as_bool());
  JsonValue s;
  ASSERT_TRUE(eventually([&] {
    s = json(c.ask(R"({"cmd":"status"})"));
    return at(s, "last_run") != nullptr;
  }));
  EXPECT_EQ(str_at(s, "last_run.exit"), "duration_elapsed");
  // Ts = 10 ms on lab-rig: 0.2 s is 20 samples.
  EXPECT_EQ(num_at(s, "last_run.loop.cycles"), 20.0);
  const std::filesystem::path rd = str_at(ok, "job.run_dir");
  for (const char* f : {"telemetry.csv", "metrics.json", "config.yaml", "run.json"}) {
    EXPECT_TRUE(std::filesystem::is_regular_file(rd / f)) << f;
  }
}

TEST(Server, GarbageIsAnsweredAndTheServerKeepsServing) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  RunningServer server(sim_config(), opt);
  {
    Conn c(opt.socket_path);
    EXPECT_EQ(error_code(c.ask("")), "bad_request");
    EXPECT_EQ(error_code(c.ask("fly away")), "bad_request");
    EXPECT_EQ(error_code(c.ask("\xff\xfe\xfd")), "bad_request");
    EXPECT_EQ(error_code(c.ask(R"({"cmd":"run","scheme":"MP","setpoint_deg":"abc"})")),
              "bad_request");
    // Over-long, in pieces: one error as soon as the limit is passed, the rest of the line dropped.
    c.send(std::string(800, 'x'));
    c.send(std::string(5000, 'y'));
    const auto over = c.line();
    ASSERT_TRUE(over.has_value());
    EXPECT_EQ(error_code(*over), "bad_request");
    EXPECT_TRUE(contains(*over, "longer than 1024 bytes")) << *over;
    c.send("zzz\n");
    // Still usable after all of it.
    EXPECT_EQ(str_at(json(c.ask(R"({"cmd":"status"})")), "state"), "idle");
    // Several requests in one write: one answer each, in order.
    c.send("{\"cmd\":\"stop\"}\n{\"cmd\":\"status\",\"text\":true}\n");
    EXPECT_TRUE(contains(*c.line(), "\"stopping\":false"));
    EXPECT_EQ(str_at(json(*c.line()), "text"), "ok idle (sim)");
  }
  // A client that sends half a line and stalls is dropped; others are served meanwhile.
  Conn stalled(opt.socket_path);
  stalled.send("{\"cmd\":");
  Conn next(opt.socket_path);
  EXPECT_EQ(str_at(json(next.ask(R"({"cmd":"status"})")), "state"), "idle");
  EXPECT_EQ(stalled.line(), std::nullopt);
  EXPECT_EQ(str_at(json(next.ask(R"({"cmd":"status"})")), "state"), "idle");
}

TEST(Server, AFullTableEvictsTheLongestIdleClientAndTheLockHolds) {
  TempDir dir;
  ServiceOptions opt = test_options(dir);
  opt.socket.max_clients = 2;
  RunningServer server(sim_config(), opt);
  Conn a(opt.socket_path);
  Conn b(opt.socket_path);
  EXPECT_TRUE(contains(a.ask(R"({"cmd":"status"})"), "idle"));
  EXPECT_TRUE(contains(b.ask(R"({"cmd":"status"})"), "idle"));
  // b asked last; a has been idle longest, so the newcomer takes a's place.
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_TRUE(contains(b.ask(R"({"cmd":"status"})"), "idle"));
  Conn third(opt.socket_path);
  EXPECT_TRUE(contains(third.ask(R"({"cmd":"status"})"), "idle"));
  EXPECT_EQ(a.line(), std::nullopt);  // evicted
  EXPECT_TRUE(contains(b.ask(R"({"cmd":"status"})"), "idle"));

  ServiceOptions second = opt;
  second.socket_path = dir.path() / "other.sock";
  second.state_dir = dir.path() / "state2";
  second.lock_path = dir.path() / "flexctl.lock";  // the first server's default lock
  try {
    Server s(sim_config(), second);
    FAIL() << "a second server took the lock";
  } catch (const std::invalid_argument& e) {
    EXPECT_TRUE(contains(e.what(), "another flexctl serve holds")) << e.what();
  }
  EXPECT_TRUE(contains(b.ask(R"({"cmd":"status"})"), "idle"));
}

TEST(Client, TalksToTheServerAndSaysWhenNoneListens) {
  TempDir dir;
  const ServiceOptions opt = test_options(dir);
  EXPECT_THROW((void)client_request(opt.socket_path, R"({"cmd":"status"})"), NoDaemonError);
  {
    RunningServer server(sim_config(), opt);
    EXPECT_EQ(str_at(service_request(opt.socket_path, R"({"cmd":"status"})"), "state"), "idle");
    EXPECT_THROW((void)service_request(opt.socket_path, R"({"cmd":"nope"})"), ServiceError);
    const std::string cli = std::string(FLEXCTL_BINARY) + " status --socket " +
                            opt.socket_path.string() + " >/dev/null 2>&1";
    EXPECT_EQ(WEXITSTATUS(std::system(cli.c_str())), 0);
    const std::string stop = std::string(FLEXCTL_BINARY) + " stop --socket " +
                             opt.socket_path.string() + " >/dev/null 2>&1";
    EXPECT_EQ(WEXITSTATUS(std::system(stop.c_str())), 0);
    EXPECT_TRUE(service_pid(opt.socket_path).has_value());
  }
  // The server removed its socket and pid file on the way out: the CLI exits 2.
  const std::string cli = std::string(FLEXCTL_BINARY) + " status --socket " +
                          opt.socket_path.string() + " >/dev/null 2>&1";
  EXPECT_EQ(WEXITSTATUS(std::system(cli.c_str())), 2);
  EXPECT_FALSE(service_pid(opt.socket_path).has_value());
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
    ASSERT_TRUE(contains(c.ask(R"({"cmd":"run","scheme":"MP","setpoint_deg":20})"), "\"ok\":true"));
    EXPECT_TRUE(notify.wait_for("STATUS=running MP"));
    notify.drain();
    EXPECT_TRUE(notify.wait_for("WATCHDOG=1"));  // running, heartbeat advancing
    EXPECT_TRUE(contains(c.ask(R"({"cmd":"stop"})"), "\"stopping\":true"));
    EXPECT_TRUE(notify.wait_for("STATUS=idle, last run MP stop_requested"));
  }
  EXPECT_TRUE(notify.wait_for("STOPPING=1"));
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
}

}  // namespace
}  // namespace flexctl::app
