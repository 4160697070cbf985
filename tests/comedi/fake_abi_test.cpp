// The fake's kernel ABI as libcomedi sees it: the errno rules of comedi_fops.c, the node it
// pretends to be, locks per open file, instruction lists, error and latency injection.

#include <comedilib.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "fake_active.hpp"
#include "fakecomedi.h"

namespace {

constexpr unsigned kAi = 0;
constexpr unsigned kAo = 1;
constexpr unsigned kDio = 2;
constexpr unsigned kUnused = 3;

class FakeComediTest : public ::testing::Test {
 protected:
  void SetUp() override {
    flexctl::testing::expect_fake_active();
    ASSERT_EQ(fakecomedi_set_board("ni-6221"), 0);
    ASSERT_EQ(fakecomedi_set_wiring("none"), 0);
    dev_ = comedi_open("/dev/comedi0");
    ASSERT_NE(dev_, nullptr) << comedi_strerror(comedi_errno());
  }
  void TearDown() override {
    if (dev_ != nullptr) comedi_close(dev_);
  }

  // One instruction through COMEDI_INSN; returns the ioctl's value, errno in err_.
  int insn(unsigned kind, unsigned subdev, unsigned chanspec, lsampl_t* data, unsigned n) {
    comedi_insn i{};
    i.insn = kind;
    i.subdev = subdev;
    i.chanspec = chanspec;
    i.data = data;
    i.n = n;
    const int r = comedi_do_insn(dev_, &i);
    err_ = comedi_errno();
    return r;
  }

  comedi_t* dev_ = nullptr;
  int err_ = 0;
};

TEST_F(FakeComediTest, LooksLikeTheBoardAndItsNode) {
  EXPECT_STREQ(comedi_get_driver_name(dev_), "ni_pcimio");
  EXPECT_STREQ(comedi_get_board_name(dev_), "pci-6221");
  EXPECT_EQ(comedi_get_version_code(dev_), 0x00074c);
  EXPECT_EQ(comedi_get_n_subdevices(dev_), 14);
  EXPECT_EQ(comedi_find_subdevice_by_type(dev_, COMEDI_SUBD_AI, 0), 0);
  EXPECT_EQ(comedi_find_subdevice_by_type(dev_, COMEDI_SUBD_AO, 0), 1);
  EXPECT_EQ(comedi_find_subdevice_by_type(dev_, COMEDI_SUBD_CALIB, 0), 5);
  EXPECT_EQ(comedi_get_subdevice_type(dev_, kUnused), COMEDI_SUBD_UNUSED);
  EXPECT_EQ(comedi_get_n_ranges(dev_, kAi, 0), 4);
  EXPECT_EQ(comedi_get_read_subdevice(dev_), -1);  // synchronous only
  // fstat (the only one libcomedi does) gives a character device, major 98, minor 0.
  struct stat st {};
  ASSERT_EQ(fstat(comedi_fileno(dev_), &st), 0);
  EXPECT_TRUE(S_ISCHR(st.st_mode));
  EXPECT_EQ(major(st.st_rdev), 98U);
  EXPECT_EQ(minor(st.st_rdev), 0U);
  char* path = comedi_get_default_calibration_path(dev_);
  ASSERT_NE(path, nullptr);
  EXPECT_STREQ(path, "/var/lib/comedi/calibrations/ni_pcimio_pci-6221_comedi0");
  std::free(path);
  // And the node is there for std::filesystem and access().
  EXPECT_TRUE(std::filesystem::is_character_file("/dev/comedi0"));
  EXPECT_EQ(access("/dev/comedi0", R_OK | W_OK), 0);
  EXPECT_FALSE(std::filesystem::exists("/dev/comedi1"));
}

TEST_F(FakeComediTest, ChecksChanspecsAndDataLikeTheKernel) {
  lsampl_t d[2] = {0, 0};
  EXPECT_EQ(insn(INSN_READ, kAi, CR_PACK(15, 3, AREF_GROUND), d, 1), 1);
  // comedi_data_read does not check the channel; the kernel does.
  EXPECT_EQ(comedi_data_read(dev_, kAi, 16, 0, AREF_GROUND, d), -1);
  EXPECT_EQ(comedi_errno(), EINVAL);
  EXPECT_EQ(insn(INSN_READ, kAi, CR_PACK(0, 4, AREF_GROUND), d, 1), -1);
  EXPECT_EQ(err_, EINVAL);
  EXPECT_EQ(insn(INSN_READ, 14, CR_PACK(0, 0, 0), d, 1), -1);  // no such subdevice
  EXPECT_EQ(err_, EINVAL);
  EXPECT_EQ(insn(INSN_READ, kUnused, CR_PACK(0, 0, 0), d, 1), -1);
  EXPECT_EQ(err_, EIO);
  d[0] = 65536;  // above maxdata: refused before the driver runs
  EXPECT_EQ(insn(INSN_WRITE, kAo, CR_PACK(0, 0, AREF_GROUND), d, 1), -1);
  EXPECT_EQ(err_, EINVAL);
  EXPECT_EQ(fakecomedi_ao_code(0), 0x8000U);
  EXPECT_EQ(insn(INSN_WRITE, kAi, CR_PACK(0, 0, AREF_GROUND), d, 1), -1);  // AI has no write
  EXPECT_EQ(err_, EINVAL);
  EXPECT_EQ(insn(INSN_READ, kAi, CR_PACK(0, 0, AREF_GROUND), d, 0), 0);  // a "hint" read
  EXPECT_EQ(comedi_data_write(dev_, kAo, 1, 0, AREF_GROUND, 1234), 1);
  EXPECT_EQ(fakecomedi_ao_code(1), 1234U);
  EXPECT_EQ(comedi_data_read(dev_, kAo, 1, 0, AREF_GROUND, d), 1);  // readback
  EXPECT_EQ(d[0], 1234U);
}

TEST_F(FakeComediTest, DigitalLinesHaveBitsAndConfig) {
  lsampl_t d[2] = {INSN_CONFIG_DIO_OUTPUT, 0};
  ASSERT_EQ(insn(INSN_CONFIG, kDio, CR_PACK(3, 0, 0), d, 1), 1);
  EXPECT_EQ(comedi_dio_get_config(dev_, kDio, 3, d), 0);
  EXPECT_EQ(d[0], static_cast<lsampl_t>(COMEDI_OUTPUT));
  unsigned bits = 0xff;
  ASSERT_EQ(comedi_dio_bitfield2(dev_, kDio, 0xff, &bits, 0), 0);
  EXPECT_EQ(bits, 1U << 3);  // only the output line follows the write; inputs read 0
  EXPECT_EQ(insn(INSN_BITS, kDio, 0, d, 1), -1);  // INSN_BITS needs n == 2
  EXPECT_EQ(err_, EINVAL);
  EXPECT_EQ(insn(INSN_BITS, kAi, 0, d, 2), -1);
  EXPECT_EQ(err_, EINVAL);
}

TEST_F(FakeComediTest, LocksBelongToTheOpenFile) {
  comedi_t* other = comedi_open("/dev/comedi0");
  ASSERT_NE(other, nullptr);
  ASSERT_EQ(comedi_lock(dev_, kAo), 0);
  EXPECT_EQ(comedi_lock(dev_, kAo), -1);  // the kernel refuses even the owner's second lock
  EXPECT_EQ(comedi_errno(), EBUSY);
  EXPECT_EQ(comedi_lock(other, kAo), -1);
  EXPECT_EQ(comedi_errno(), EBUSY);
  EXPECT_EQ(comedi_data_write(other, kAo, 0, 0, AREF_GROUND, 1), -1);
  EXPECT_EQ(comedi_errno(), EACCES);
  EXPECT_EQ(comedi_unlock(other, kAo), -1);
  EXPECT_EQ(comedi_errno(), EACCES);
  EXPECT_NE(comedi_get_subdevice_flags(dev_, kAo) & SDF_LOCK_OWNER, 0);
  EXPECT_EQ(comedi_get_subdevice_flags(other, kAo) & SDF_LOCK_OWNER, 0);
  EXPECT_NE(comedi_get_subdevice_flags(other, kAo) & SDF_LOCKED, 0);

  // A dup()ed descriptor is the same open file: it owns the lock too, and the lock lives until
  // the last descriptor closes.
  const int copy = dup(comedi_fileno(dev_));
  ASSERT_GE(copy, 0);
  comedi_close(dev_);
  dev_ = nullptr;
  lsampl_t d = 7;
  comedi_insn i{};
  i.insn = INSN_WRITE;
  i.n = 1;
  i.data = &d;
  i.subdev = kAo;
  i.chanspec = CR_PACK(0, 0, AREF_GROUND);
  EXPECT_EQ(ioctl(copy, COMEDI_INSN, &i), 1);
  EXPECT_EQ(comedi_lock(other, kAo), -1);
  close(copy);
  EXPECT_EQ(comedi_lock(other, kAo), 0);
  comedi_close(other);
}

TEST_F(FakeComediTest, AFailingInsnlistFailsWholeAfterTheEarlierInstructionsRan) {
  lsampl_t w = 4000;
  lsampl_t r = 0;
  comedi_insn insns[2]{};
  insns[0].insn = INSN_WRITE;
  insns[0].n = 1;
  insns[0].data = &w;
  insns[0].subdev = kAo;
  insns[0].chanspec = CR_PACK(0, 0, AREF_GROUND);
  insns[1].insn = INSN_READ;
  insns[1].n = 1;
  insns[1].data = &r;
  insns[1].subdev = kAi;
  insns[1].chanspec = CR_PACK(40, 0, AREF_GROUND);  // no channel 40
  comedi_insnlist list{2, insns};
  EXPECT_EQ(comedi_do_insnlist(dev_, &list), -1);
  EXPECT_EQ(comedi_errno(), EINVAL);
  EXPECT_EQ(fakecomedi_ao_code(0), 4000U);  // the write before the failure took effect
  insns[1].chanspec = CR_PACK(4, 0, AREF_GROUND);
  EXPECT_EQ(comedi_do_insnlist(dev_, &list), 2);  // the kernel returns n_insns
  insns[1].n = 65537;
  EXPECT_EQ(comedi_do_insnlist(dev_, &list), -1);
  EXPECT_EQ(comedi_errno(), EINVAL);
}

TEST_F(FakeComediTest, SpecialInstructionsAndIoctlsWithoutAsyncSupport) {
  lsampl_t t[2] = {0, 0};
  timespec now{};
  clock_gettime(CLOCK_REALTIME, &now);
  ASSERT_EQ(insn(INSN_GTOD, 0, 0, t, 2), 2);
  EXPECT_LE(static_cast<long>(t[0]) - static_cast<long>(now.tv_sec), 1L);
  EXPECT_GE(static_cast<long>(t[0]), static_cast<long>(now.tv_sec));
  EXPECT_LT(t[1], 1000000U);
  EXPECT_EQ(insn(INSN_GTOD, 0, 0, t, 1), -1);
  EXPECT_EQ(err_, EINVAL);
  EXPECT_EQ(comedi_data_read_delayed(dev_, kAi, 0, 0, AREF_GROUND, t, 50000), 3);
  lsampl_t wait = 100000;  // INSN_WAIT is limited to < 100 us
  EXPECT_EQ(insn(INSN_WAIT, 0, 0, &wait, 1), -1);
  EXPECT_EQ(err_, EINVAL);

  comedi_cmd cmd{};
  cmd.subdev = kAi;
  EXPECT_EQ(comedi_command_test(dev_, &cmd), -1);
  EXPECT_EQ(comedi_errno(), 0x1007);  // libcomedi maps the kernel's EIO to ECMDNOTSUPP
  EXPECT_EQ(comedi_cancel(dev_, kAi), -1);
  EXPECT_EQ(comedi_errno(), EINVAL);
  EXPECT_EQ(comedi_poll(dev_, kAi), 0);
  EXPECT_EQ(comedi_get_buffer_size(dev_, kAi), 0);
  EXPECT_EQ(comedi_get_buffer_contents(dev_, kAi), 0);
  EXPECT_EQ(comedi_set_read_subdevice(dev_, kAi), -1);
  EXPECT_EQ(comedi_errno(), EINVAL);
  // Unknown requests are ENOTTY, and the request is compared as 32 bits: libcomedi passes
  // COMEDI_DEVINFO sign-extended.
  EXPECT_EQ(ioctl(comedi_fileno(dev_), _IO('d', 0x40), 0UL), -1);
  EXPECT_EQ(errno, ENOTTY);
  comedi_devinfo info{};
  const unsigned long extended =
      static_cast<unsigned long>(static_cast<long>(static_cast<int>(COMEDI_DEVINFO)));
  EXPECT_EQ(ioctl(comedi_fileno(dev_), extended, &info), 0);
  EXPECT_STREQ(info.board_name, "pci-6221");
}

TEST_F(FakeComediTest, InjectedErrorsHitTheNthCallForMCalls) {
  ASSERT_EQ(fakecomedi_inject_errno(FAKECOMEDI_READ, ETIMEDOUT, 3, 2), 0);
  lsampl_t d = 0;
  int failures = 0;
  for (int k = 0; k < 8; ++k) {
    const int r = comedi_data_read(dev_, kAi, 0, 0, AREF_GROUND, &d);
    if (r < 0) {
      EXPECT_EQ(comedi_errno(), ETIMEDOUT);
      EXPECT_TRUE(k == 3 || k == 4) << k;
      ++failures;
    }
  }
  EXPECT_EQ(failures, 2);
  // Writes are not reads: an AO write never trips the read injection, and vice versa.
  ASSERT_EQ(fakecomedi_inject_errno(FAKECOMEDI_WRITE, EIO, 0, FAKECOMEDI_FOREVER), 0);
  EXPECT_EQ(comedi_data_read(dev_, kAi, 0, 0, AREF_GROUND, &d), 1);
  EXPECT_EQ(comedi_data_write(dev_, kAo, 0, 0, AREF_GROUND, 100), -1);
  EXPECT_EQ(comedi_data_write(dev_, kAo, 0, 0, AREF_GROUND, 100), -1);
  EXPECT_EQ(comedi_errno(), EIO);
  EXPECT_EQ(fakecomedi_ao_code(0), 0x8000U);
  fakecomedi_counters c{};
  fakecomedi_get_counters(&c);
  EXPECT_EQ(c.injected_errors, 4U);
  ASSERT_EQ(fakecomedi_inject_errno(FAKECOMEDI_WRITE, EIO, 0, 0), 0);  // count 0 clears
  EXPECT_EQ(comedi_data_write(dev_, kAo, 0, 0, AREF_GROUND, 100), 1);
}

TEST_F(FakeComediTest, LatencyIsAddedToEveryInstruction) {
  constexpr long kLatencyNs = 2000000;
  fakecomedi_set_latency_ns(kLatencyNs);
  lsampl_t d[2] = {0, 0};
  comedi_insn insns[2]{};
  for (unsigned k = 0; k < 2; ++k) {
    insns[k].insn = INSN_READ;
    insns[k].n = 1;
    insns[k].data = &d[k];
    insns[k].subdev = kAi;
    insns[k].chanspec = CR_PACK(k, 0, AREF_GROUND);
  }
  comedi_insnlist list{2, insns};
  timespec t0{};
  timespec t1{};
  clock_gettime(CLOCK_MONOTONIC, &t0);
  ASSERT_EQ(comedi_do_insnlist(dev_, &list), 2);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  // A lower bound only (a sleep never ends early); no upper bound is asserted on a shared VM.
  const long elapsed_ns = (t1.tv_sec - t0.tv_sec) * 1000000000L + (t1.tv_nsec - t0.tv_nsec);
  EXPECT_GE(elapsed_ns, 2 * kLatencyNs);
  fakecomedi_set_latency_ns(0);
}

TEST_F(FakeComediTest, WithoutAFixedStepThePlantFollowsTheMonotonicClock) {
  comedi_close(dev_);
  dev_ = nullptr;
  ASSERT_EQ(fakecomedi_set_wiring("beam"), 0);
  ASSERT_EQ(fakecomedi_set_step_ms(0.0), 0);
  dev_ = comedi_open("/dev/comedi0");
  ASSERT_NE(dev_, nullptr);
  lsampl_t d = 0;
  ASSERT_EQ(comedi_data_read(dev_, kAi, 0, 0, AREF_GROUND, &d), 1);  // starts the plant clock
  fakecomedi_plant_state before{};
  fakecomedi_get_plant_state(&before);
  EXPECT_EQ(before.t_s, 0.0);
  constexpr long kSleepNs = 30000000;
  timespec pause{0, kSleepNs};
  nanosleep(&pause, nullptr);
  ASSERT_EQ(comedi_data_read(dev_, kAi, 0, 0, AREF_GROUND, &d), 1);
  fakecomedi_plant_state after{};
  fakecomedi_get_plant_state(&after);
  // At least the time slept, on whole 1 ms sub-steps (a lower bound only: sleeps never end
  // early, while a loaded VM may add any amount).
  EXPECT_GE(after.t_s, 0.029);
  fakecomedi_counters c{};
  fakecomedi_get_counters(&c);
  EXPECT_EQ(static_cast<double>(c.plant_substeps), std::round(after.t_s / 1e-3));
}

TEST_F(FakeComediTest, AiReadsThePinnedVoltageThroughTheBoardError) {
  // +-10 V range of the fake ni-6221: v_seen = 1.0025 v + 6 mV, then the nearest code.
  ASSERT_EQ(fakecomedi_set_ai_volts(2, 5.0), 0);
  lsampl_t d = 0;
  ASSERT_EQ(comedi_data_read(dev_, kAi, 2, 0, AREF_GROUND, &d), 1);
  const double expected = ((1.0025 * 5.0 + 6e-3) + 10.0) / 20.0 * 65535.0;
  EXPECT_NEAR(static_cast<double>(d), expected, 0.5);
  EXPECT_EQ(fakecomedi_set_ai_volts(16, 1.0), -1);
  EXPECT_EQ(fakecomedi_set_ai_volts(0, NAN), -1);
  ASSERT_EQ(fakecomedi_release_ai(2), 0);
  ASSERT_EQ(comedi_data_read(dev_, kAi, 2, 0, AREF_GROUND, &d), 1);
  EXPECT_NEAR(static_cast<double>(d), (6e-3 + 10.0) / 20.0 * 65535.0, 0.5);  // 0 V again
}

TEST_F(FakeComediTest, ResetIsRefusedWhileTheNodeIsOpen) {
  EXPECT_EQ(fakecomedi_reset(), -1);
  EXPECT_EQ(errno, EBUSY);
  comedi_close(dev_);
  dev_ = nullptr;
  EXPECT_EQ(fakecomedi_set_board("pci-9999"), -1);
  EXPECT_EQ(errno, EINVAL);
  EXPECT_EQ(fakecomedi_set_board("comedi_test"), 0);
  EXPECT_STREQ(fakecomedi_board(), "comedi_test");
}

TEST_F(FakeComediTest, TheSoftcalFixtureParsesAndNamesTheBoard) {
  const std::string path =
      std::string(FLEXCTL_SOURCE_DIR) + "/tests/comedi/fixtures/ni_pcimio_pci-6221_comedi0";
  comedi_calibration_t* cal = comedi_parse_calibration_file(path.c_str());
  ASSERT_NE(cal, nullptr);
  EXPECT_STREQ(cal->driver_name, "ni_pcimio");
  EXPECT_STREQ(cal->board_name, "pci-6221");
  EXPECT_EQ(cal->num_settings, 6U);  // 4 AI ranges, 2 AO channels
  comedi_polynomial_t p{};
  for (unsigned r = 0; r < 4; ++r) {
    EXPECT_EQ(comedi_get_softcal_converter(kAi, 9, r, COMEDI_TO_PHYSICAL, cal, &p), 0) << r;
    EXPECT_EQ(p.order, 1U);
  }
  // AO: per channel, FROM given and TO filled in by the parser (order 1).
  EXPECT_EQ(comedi_get_softcal_converter(kAo, 1, 0, COMEDI_FROM_PHYSICAL, cal, &p), 0);
  EXPECT_EQ(comedi_get_softcal_converter(kAo, 1, 0, COMEDI_TO_PHYSICAL, cal, &p), 0);
  EXPECT_EQ(comedi_get_softcal_converter(kAo, 2, 0, COMEDI_TO_PHYSICAL, cal, &p), -1);
  comedi_cleanup_calibration(cal);
}

}  // namespace
