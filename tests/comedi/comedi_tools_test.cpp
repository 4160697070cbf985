// Comedi's own tools against the LD_PRELOADed fake: they print "BUG ..." lines or fail when a
// fake drifts from the kernel ABI (docs/comedi-fake.md, 'Detecting drift from the real ABI'),
// and they exercise the out-of-process configuration (FAKECOMEDI_* variables) the end-to-end
// runs rely on.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cctype>
#include <cstdio>
#include <set>
#include <sstream>
#include <string>

namespace {

using ::testing::HasSubstr;
using ::testing::Not;

struct ToolRun {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

// Runs `command` with the fake preloaded and `env` (NAME=value ...) before it.
ToolRun run_with_fake(const std::string& env, const std::string& command) {
  // detect_leaks=0: under FLEXCTL_SANITIZE the preloaded ASan runtime would report the tools'
  // own leaks at exit.
  const std::string line = "env LD_PRELOAD=" + std::string(FAKECOMEDI_PRELOAD) +
                           " ASAN_OPTIONS=detect_leaks=0 FAKECOMEDI_TRACE=1 " + env + " " +
                           command + " 2>&1";
  ToolRun r;
  FILE* pipe = popen(line.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

// The fake served the tool: a wrong LD_PRELOAD only earns an ld.so warning (docs/comedi-fake.md,
// 'Pitfalls', 'A wrong LD_PRELOAD is only a warning').
void expect_fake_served(const ToolRun& r, const std::string& node) {
  ASSERT_THAT(r.output, HasSubstr("fakecomedi: " + node + " ioctl"))
      << "the fake was not preloaded:\n"
      << r.output;
}

// Subdevices under which comedi_test printed an "E:" or "W:" line.
std::set<int> subdevices_with_complaints(const std::string& output) {
  std::set<int> out;
  std::istringstream in(output);
  std::string line;
  int subdevice = -1;
  while (std::getline(in, line)) {
    // "I: subdevice 3" opens a section ("I: subdevice type: ..." is inside one).
    if (line.rfind("I: subdevice ", 0) == 0 && line.size() > 13 &&
        std::isdigit(static_cast<unsigned char>(line[13])) != 0) {
      subdevice = std::stoi(line.substr(13));
    }
    if (line.rfind("E:", 0) == 0 || line.rfind("W:", 0) == 0) out.insert(subdevice);
  }
  return out;
}

TEST(ComediTools, BoardInfoAcceptsTheComediTestBoard) {
  const ToolRun r =
      run_with_fake("FAKECOMEDI_BOARD=comedi_test", COMEDI_BOARD_INFO " -v /dev/comedi0");
  expect_fake_served(r, "/dev/comedi0");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("BUG")));
  EXPECT_THAT(r.output, HasSubstr("driver name: comedi_test"));
  EXPECT_THAT(r.output, HasSubstr("number of subdevices: 2"));
  EXPECT_THAT(r.output, HasSubstr("all chans: [-10 V,10 V] [-5 V,5 V]"));
}

TEST(ComediTools, BoardInfoAcceptsTheNi6221Board) {
  const ToolRun r = run_with_fake("FAKECOMEDI_BOARD=ni-6221", COMEDI_BOARD_INFO " -v /dev/comedi0");
  expect_fake_served(r, "/dev/comedi0");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("BUG")));
  EXPECT_THAT(r.output, HasSubstr("driver name: ni_pcimio"));
  EXPECT_THAT(r.output, HasSubstr("board name: pci-6221"));
  EXPECT_THAT(r.output, HasSubstr("number of subdevices: 14"));
  EXPECT_THAT(r.output, HasSubstr("SDF_SOFT_CALIBRATED"));
  EXPECT_THAT(r.output, HasSubstr("all chans: [-10 V,10 V] [-5 V,5 V] [-1 V,1 V] [-0.2 V,0.2 V]"));
}

TEST(ComediTools, ComediTestPassesOnTheComediTestBoard) {
  const ToolRun r =
      run_with_fake("FAKECOMEDI_BOARD=comedi_test", COMEDI_TEST_TOOL " -f /dev/comedi0");
  expect_fake_served(r, "/dev/comedi0");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("BUG")));
  EXPECT_EQ(subdevices_with_complaints(r.output), std::set<int>{}) << r.output;
  EXPECT_THAT(r.output, HasSubstr("comedi_do_insn returned 1, good"));
  EXPECT_THAT(r.output, HasSubstr("got EIO, good"));  // cmd_no_cmd
}

TEST(ComediTools, ComediTestPassesOnTheNi6221Board) {
  const ToolRun r = run_with_fake("FAKECOMEDI_BOARD=ni-6221", COMEDI_TEST_TOOL " -f /dev/comedi0");
  expect_fake_served(r, "/dev/comedi0");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("BUG")));
  // Only the CALIB (5) and SERIAL (9) subdevices complain: the ni_pcimio driver gives them no
  // insn_read, so the real kernel answers their reads with EINVAL too.
  EXPECT_EQ(subdevices_with_complaints(r.output), (std::set<int>{5, 9})) << r.output;
}

TEST(ComediTools, ErrorsCanBeInjectedFromTheEnvironment) {
  const ToolRun r = run_with_fake("FAKECOMEDI_BOARD=ni-6221 FAKECOMEDI_INJECT=read:EIO:after=0",
                                  COMEDI_TEST_TOOL " -f /dev/comedi0 -s 0 -t insn_read");
  expect_fake_served(r, "/dev/comedi0");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("E: comedi_do_insn: Input/output error"));
}

TEST(ComediTools, AMalformedVariableStopsTheProgram) {
  const ToolRun r =
      run_with_fake("FAKECOMEDI_INJECT=read:EIO:sometimes", COMEDI_BOARD_INFO " /dev/comedi0");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("fakecomedi: FAKECOMEDI_INJECT=\"read:EIO:sometimes\""));
}

TEST(ComediTools, OnlyTheConfiguredNodesAreFaked) {
  const ToolRun three =
      run_with_fake("FAKECOMEDI_PATHS=/dev/comedi3", COMEDI_BOARD_INFO " /dev/comedi3");
  expect_fake_served(three, "/dev/comedi3");
  EXPECT_EQ(three.exit_code, 0) << three.output;
  const ToolRun zero =
      run_with_fake("FAKECOMEDI_PATHS=/dev/comedi3", COMEDI_BOARD_INFO " /dev/comedi0");
  EXPECT_NE(zero.exit_code, 0);
  EXPECT_THAT(zero.output, Not(HasSubstr("fakecomedi: /dev/comedi0")));
}

}  // namespace
