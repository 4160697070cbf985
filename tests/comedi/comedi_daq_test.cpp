// ComediDaq through the real libcomedi against the fake ni-6221 and comedi_test boards.

#include "flexctl/hal/comedi_daq.hpp"

#include <comedilib.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include "fake_active.hpp"
#include "fakecomedi.h"
#include "support/alloc_counter.hpp"

namespace flexctl::hal {
namespace {

using ::testing::HasSubstr;

const std::string kFixture =
    std::string(FLEXCTL_SOURCE_DIR) + "/tests/comedi/fixtures/ni_pcimio_pci-6221_comedi0";

// One LSB of a 16-bit converter on a range [lo, hi] [V]: the resolution bound of softcal
// readings (the fake's ADC rounds to the nearest code) and of DAC outputs.
double lsb(double lo, double hi) { return (hi - lo) / 65535.0; }
const double kLsb10 = lsb(-10.0, 10.0);

// The fake ni-6221's analog error (tests/comedi/fakecomedi/emulator.cpp, kBoards): AI on the
// +-10 V and +-1 V ranges, AO channels 0 and 1; v_seen = (1 + gain) v + offset.
struct AnalogError {
  double gain;
  double offset_v;
};
constexpr AnalogError kAiError10V{+2.5e-3, +6.0e-3};
constexpr AnalogError kAiError1V{-1.5e-3, -6.0e-4};
constexpr AnalogError kAoError[2] = {{-2.0e-3, +4.0e-3}, {+1.5e-3, -3.0e-3}};

// The lab-rig amplifiers (AmplifiersParams defaults).
constexpr double kMotorGain = 2.4;
constexpr double kPztGain = 20.0;

DaqParams ni6221_params() {
  DaqParams p;
  p.backend = "comedi";
  p.device = "/dev/comedi0";
  p.calibration_file = kFixture;
  return p;
}

std::string construction_error(const DaqParams& p) {
  try {
    const ComediDaq daq(p, AmplifiersParams{});
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no exception)";
}

class ComediDaqTest : public ::testing::Test {
 protected:
  void SetUp() override {
    flexctl::testing::expect_fake_active();
    ASSERT_EQ(fakecomedi_set_board("ni-6221"), 0);
    ASSERT_EQ(fakecomedi_set_wiring("none"), 0);
  }
};

TEST_F(ComediDaqTest, OpensTheNi6221AndFindsItsSubdevices) {
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  EXPECT_EQ(daq.ai_subdevice(), 0U);
  EXPECT_EQ(daq.ao_subdevice(), 1U);
  EXPECT_EQ(daq.calibration_file(), kFixture);
  for (const DaqChannel c :
       {DaqChannel::kThetaIn, DaqChannel::kStrainIn, DaqChannel::kMotorOut, DaqChannel::kPztOut}) {
    EXPECT_EQ(daq.calibration_source(c), CalibrationSource::kSoftcal);
  }
  // Construction leaves both outputs at 0 V (within the DAC's resolution).
  EXPECT_NEAR(fakecomedi_ao_volts(0), 0.0, kLsb10);
  EXPECT_NEAR(fakecomedi_ao_volts(1), 0.0, kLsb10);

  const std::string text = daq.describe();
  EXPECT_THAT(text, HasSubstr("driver:      ni_pcimio"));
  EXPECT_THAT(text, HasSubstr("board:       pci-6221"));
  EXPECT_THAT(text, HasSubstr("subdevices:  14"));
  EXPECT_THAT(text,
              HasSubstr("\n   0  ai       channels 16    maxdata 65535       ranges [-10, 10] "
                        "V, [-5, 5] V, [-1, 1] V, [-0.2, 0.2] V  soft-calibrated  [in use, "
                        "locked]\n"));
  EXPECT_THAT(text,
              HasSubstr("\n   1  ao       channels 2     maxdata 65535       ranges [-10, 10] "
                        "V  soft-calibrated  [in use, locked]\n"));
  EXPECT_THAT(text, HasSubstr("\n   3  unused\n"));
  EXPECT_THAT(text,
              HasSubstr("\n   5  calib    channels 1     maxdata 0           ranges [0, 1]\n"));
  EXPECT_THAT(text, HasSubstr("\n  daq.theta_in   ai subdevice 0 channel 0  range 0 [-10, 10] V  "
                              "maxdata 65535  softcal\n"));
  EXPECT_THAT(text, HasSubstr("\n  daq.pzt_out    ao subdevice 1 channel 1  range 0 [-10, 10] V  "
                              "maxdata 65535  softcal\n"));
  EXPECT_THAT(text, HasSubstr("calibration: " + kFixture + " (softcal)"));
}

TEST_F(ComediDaqTest, EachPhaseOfASampleIsOneInsnlist) {
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  fakecomedi_counters before{};
  fakecomedi_get_counters(&before);
  DaqInputs in;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  DaqOutputs applied;
  ASSERT_EQ(daq.write(DaqOutputs{1.0, 2.0}, applied), IoStatus::kOk);
  fakecomedi_counters after{};
  fakecomedi_get_counters(&after);
  EXPECT_EQ(after.insnlist_ioctls - before.insnlist_ioctls, 2U);
  EXPECT_EQ(after.insn_ioctls - before.insn_ioctls, 0U);
  EXPECT_EQ(after.ai_reads - before.ai_reads, 2U);
  EXPECT_EQ(after.ao_writes - before.ao_writes, 2U);
}

TEST_F(ComediDaqTest, SoftcalCorrectsTheBoardErrorThatHardcalReports) {
  DaqParams hard = ni6221_params();
  // Nothing at the default path (/var/lib/comedi/calibrations/...): the optional default falls
  // back to hardcal, which is how an uncalibrated M-series board reads.
  hard.calibration_file.clear();
  ASSERT_FALSE(std::filesystem::exists("/var/lib/comedi/calibrations/ni_pcimio_pci-6221_comedi0"));
  for (const double v : {-9.3, -2.5, 0.0, 0.731, 4.2, 9.1}) {
    SCOPED_TRACE(v);
    ASSERT_EQ(fakecomedi_set_ai_volts(0, v), 0);
    DaqInputs in;
    {
      ComediDaq daq(ni6221_params(), AmplifiersParams{});
      ASSERT_EQ(daq.read(in), IoStatus::kOk);
      EXPECT_NEAR(in.v_theta_v, v, kLsb10);
    }
    {
      ComediDaq daq(hard, AmplifiersParams{});
      EXPECT_EQ(daq.calibration_source(DaqChannel::kThetaIn), CalibrationSource::kHardcal);
      ASSERT_EQ(daq.read(in), IoStatus::kOk);
      // Off by exactly the injected error, to the ADC's resolution.
      EXPECT_NEAR(in.v_theta_v, (1.0 + kAiError10V.gain) * v + kAiError10V.offset_v, kLsb10);
    }
  }
  // The error is large enough to matter: 9.1 V reads 29 mV (95 LSB) high without softcal.
  EXPECT_GT((kAiError10V.gain * 9.1 + kAiError10V.offset_v) / kLsb10, 90.0);
}

TEST_F(ComediDaqTest, SoftcalUsesThePolynomialOfTheConfiguredRange) {
  DaqParams p = ni6221_params();
  p.strain_in.min_v = -1.0;
  p.strain_in.max_v = 1.0;
  const double v = 0.734;
  ASSERT_EQ(fakecomedi_set_ai_volts(1, v), 0);
  DaqInputs in;
  {
    ComediDaq daq(p, AmplifiersParams{});
    ASSERT_EQ(daq.read(in), IoStatus::kOk);
    EXPECT_NEAR(in.v_vib_v, v, lsb(-1.0, 1.0));
  }
  p.calibration_file.clear();
  ComediDaq daq(p, AmplifiersParams{});
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_NEAR(in.v_vib_v, (1.0 + kAiError1V.gain) * v + kAiError1V.offset_v, lsb(-1.0, 1.0));
}

TEST_F(ComediDaqTest, SoftcalCorrectsTheOutputs) {
  const DaqOutputs cmd{3.0, -57.0};  // actuator volts: DAQ 1.25 V and -2.85 V
  DaqOutputs applied;
  {
    ComediDaq daq(ni6221_params(), AmplifiersParams{});
    ASSERT_EQ(daq.write(cmd, applied), IoStatus::kOk);
    EXPECT_NEAR(fakecomedi_ao_volts(0), cmd.v_m_v / kMotorGain, kLsb10);
    EXPECT_NEAR(fakecomedi_ao_volts(1), cmd.v_p_v / kPztGain, kLsb10);
    // `applied` is the actuator voltage of the code written, within half an LSB of the command.
    EXPECT_NEAR(applied.v_m_v, cmd.v_m_v, kMotorGain * kLsb10);
    EXPECT_NEAR(applied.v_p_v, cmd.v_p_v, kPztGain * kLsb10);
    EXPECT_EQ(daq.last_codes().motor_out, fakecomedi_ao_code(0));
  }
  DaqParams hard = ni6221_params();
  hard.calibration_file.clear();
  ComediDaq daq(hard, AmplifiersParams{});
  ASSERT_EQ(daq.write(cmd, applied), IoStatus::kOk);
  for (unsigned ch = 0; ch < 2; ++ch) {
    const double daq_v = ch == 0 ? cmd.v_m_v / kMotorGain : cmd.v_p_v / kPztGain;
    EXPECT_NEAR(fakecomedi_ao_volts(ch), (1.0 + kAoError[ch].gain) * daq_v + kAoError[ch].offset_v,
                kLsb10);
  }
}

TEST_F(ComediDaqTest, InputAtARailSetsTheSaturationFlag) {
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  DaqInputs in;
  ASSERT_EQ(fakecomedi_set_ai_volts(0, 12.0), 0);
  ASSERT_EQ(fakecomedi_set_ai_volts(1, 0.5), 0);
  EXPECT_EQ(daq.read(in), IoStatus::kSaturated);
  EXPECT_TRUE(in.theta_saturated);
  EXPECT_FALSE(in.vib_saturated);
  EXPECT_EQ(daq.last_codes().theta_in, 65535U);

  ASSERT_EQ(fakecomedi_set_ai_volts(0, 0.5), 0);
  ASSERT_EQ(fakecomedi_set_ai_volts(1, -10.5), 0);
  EXPECT_EQ(daq.read(in), IoStatus::kSaturated);
  EXPECT_FALSE(in.theta_saturated);
  EXPECT_TRUE(in.vib_saturated);
  EXPECT_EQ(daq.last_codes().strain_in, 0U);

  ASSERT_EQ(fakecomedi_set_ai_volts(1, 0.5), 0);
  EXPECT_EQ(daq.read(in), IoStatus::kOk);
}

TEST_F(ComediDaqTest, OutputsBeyondWhatTheDacCanProduceAreClampedAndReported) {
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  DaqOutputs applied;
  // 24 V at the motor is 10 V at the DAQ, within the amplifier limit; the miscalibrated AO 0
  // (gain -0.2 %, +4 mV) needs code 65587 for it, so the code is clamped to 65535.
  EXPECT_EQ(daq.write(DaqOutputs{24.0, 0.0}, applied), IoStatus::kSaturated);
  EXPECT_EQ(fakecomedi_ao_code(0), 65535U);
  EXPECT_LT(applied.v_m_v, 24.0);
  EXPECT_NEAR(applied.v_m_v / kMotorGain, fakecomedi_ao_volts(0), kLsb10);
  // The low rail: -24 V needs code -48 on this channel.
  EXPECT_EQ(daq.write(DaqOutputs{-24.0, 0.0}, applied), IoStatus::kSaturated);
  EXPECT_EQ(fakecomedi_ao_code(0), 0U);
  EXPECT_EQ(daq.write(DaqOutputs{23.0, -190.0}, applied), IoStatus::kOk);
}

TEST_F(ComediDaqTest, InjectedReadErrorIsAReadErrorAndLeavesTheInputsAlone) {
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  ASSERT_EQ(fakecomedi_set_ai_volts(0, 1.0), 0);
  ASSERT_EQ(fakecomedi_inject_errno(FAKECOMEDI_READ, EIO, 2, 1), 0);
  DaqInputs in;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  in.v_theta_v = -123.0;
  EXPECT_EQ(daq.read(in), IoStatus::kReadError);
  EXPECT_EQ(daq.last_errno(), EIO);
  EXPECT_EQ(in.v_theta_v, -123.0);
  EXPECT_EQ(daq.read(in), IoStatus::kOk);  // one failure only
  EXPECT_NEAR(in.v_theta_v, 1.0, kLsb10);
}

TEST_F(ComediDaqTest, InjectedWriteErrorIsAWriteErrorAndMakeSafeZeroesTheOutputs) {
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  DaqOutputs applied;
  ASSERT_EQ(daq.write(DaqOutputs{12.0, 150.0}, applied), IoStatus::kOk);
  ASSERT_NEAR(fakecomedi_ao_volts(0), 5.0, kLsb10);
  ASSERT_NEAR(fakecomedi_ao_volts(1), 7.5, kLsb10);
  ASSERT_EQ(fakecomedi_inject_errno(FAKECOMEDI_WRITE, EIO, 0, 1), 0);
  EXPECT_EQ(daq.write(DaqOutputs{6.0, 40.0}, applied), IoStatus::kWriteError);
  EXPECT_EQ(daq.last_errno(), EIO);
  EXPECT_TRUE(std::isnan(applied.v_m_v));  // unknown: the card may hold anything now
  EXPECT_TRUE(std::isnan(applied.v_p_v));
  EXPECT_EQ(daq.make_safe(), IoStatus::kOk);
  EXPECT_NEAR(fakecomedi_ao_volts(0), 0.0, kLsb10);
  EXPECT_NEAR(fakecomedi_ao_volts(1), 0.0, kLsb10);
}

TEST_F(ComediDaqTest, DestructionZeroesTheOutputsAndReleasesTheCard) {
  {
    ComediDaq daq(ni6221_params(), AmplifiersParams{});
    DaqOutputs applied;
    ASSERT_EQ(daq.write(DaqOutputs{-12.0, 100.0}, applied), IoStatus::kOk);
    ASSERT_NEAR(fakecomedi_ao_volts(0), -5.0, kLsb10);
  }
  EXPECT_NEAR(fakecomedi_ao_volts(0), 0.0, kLsb10);
  EXPECT_NEAR(fakecomedi_ao_volts(1), 0.0, kLsb10);
  EXPECT_EQ(fakecomedi_set_board("ni-6221"), 0) << "a descriptor of the device is still open";
  const ComediDaq again(ni6221_params(), AmplifiersParams{});
}

TEST_F(ComediDaqTest, RefusesAChannelTheBoardLacks) {
  DaqParams p = ni6221_params();
  p.theta_in.channel = 16;
  EXPECT_EQ(construction_error(p),
            "daq.theta_in.channel = 16: board pci-6221 on /dev/comedi0 has no such channel "
            "(analog input subdevice 0 has 16 channels, 0..15)");
  p = ni6221_params();
  p.pzt_out.channel = 2;
  EXPECT_EQ(construction_error(p),
            "daq.pzt_out.channel = 2: board pci-6221 on /dev/comedi0 has no such channel "
            "(analog output subdevice 1 has 2 channels, 0..1)");
  p = ni6221_params();
  p.strain_in.channel = 0;
  EXPECT_EQ(construction_error(p),
            "daq.strain_in.channel = 0 is the same channel as daq.theta_in.channel");
}

TEST_F(ComediDaqTest, RefusesARangeTheBoardLacks) {
  DaqParams p = ni6221_params();
  p.theta_in.min_v = -2.0;
  p.theta_in.max_v = 2.0;
  EXPECT_EQ(construction_error(p),
            "daq.theta_in: range [-2, 2] V (min_v, max_v) is not a range of pci-6221 analog "
            "input subdevice 0 channel 0; available: [-10, 10] V, [-5, 5] V, [-1, 1] V, "
            "[-0.2, 0.2] V");
  p = ni6221_params();
  p.motor_out.min_v = -5.0;
  p.motor_out.max_v = 5.0;
  EXPECT_EQ(construction_error(p),
            "daq.motor_out: range [-5, 5] V (min_v, max_v) is not a range of pci-6221 analog "
            "output subdevice 1 channel 0; available: [-10, 10] V");
}

TEST_F(ComediDaqTest, AMissingDeviceThrowsWithThePath) {
  DaqParams p = ni6221_params();
  p.device = "/dev/comedi7";
  EXPECT_EQ(construction_error(p),
            "cannot open DAQ device /dev/comedi7: No such file or directory");
}

TEST_F(ComediDaqTest, ASecondDaqOnTheSameDeviceIsRefused) {
  const ComediDaq first(ni6221_params(), AmplifiersParams{});
  EXPECT_EQ(construction_error(ni6221_params()),
            "DAQ device /dev/comedi0 is in use by another process (it holds the device's lock)");
}

TEST_F(ComediDaqTest, ASubdeviceLockedByAnotherOpenerIsRefused) {
  // A program that only takes comedi_lock (no flock), e.g. a calibration tool.
  comedi_t* other = comedi_open("/dev/comedi0");
  ASSERT_NE(other, nullptr);
  ASSERT_EQ(comedi_lock(other, 1), 0);
  EXPECT_EQ(construction_error(ni6221_params()),
            "analog output subdevice 1 of /dev/comedi0 is locked by another process");
  comedi_close(other);  // the kernel drops the locks of a closed file
  const ComediDaq daq(ni6221_params(), AmplifiersParams{});
}

TEST_F(ComediDaqTest, RefusesAConfiguredCalibrationFileThatIsMissingOrForAnotherBoard) {
  DaqParams p = ni6221_params();
  p.calibration_file = "/nonexistent/pci-6221.cal";
  EXPECT_EQ(construction_error(p),
            "daq.calibration_file = /nonexistent/pci-6221.cal: cannot read it: No such file or "
            "directory");

  const std::filesystem::path garbage =
      std::filesystem::temp_directory_path() / "flexctl_comedi_garbage.cal";
  std::ofstream(garbage) << "{\n\tdriver_name => \"ni_pcimio\",\n\tcalibrations => [ {\n";
  p.calibration_file = garbage.string();
  EXPECT_EQ(construction_error(p), "daq.calibration_file = " + garbage.string() +
                                       ": not a Comedi calibration file (libcomedi cannot parse "
                                       "it)");
  std::filesystem::remove(garbage);

  const std::filesystem::path other =
      std::filesystem::temp_directory_path() / "flexctl_comedi_pci-6229.cal";
  {
    std::ifstream in(kFixture);
    std::stringstream text;
    text << in.rdbuf();
    std::string s = text.str();
    const std::string board = "board_name => \"pci-6221\"";
    ASSERT_NE(s.find(board), std::string::npos);
    s.replace(s.find(board), board.size(), "board_name => \"pci-6229\"");
    std::ofstream(other) << s;
  }
  p.calibration_file = other.string();
  EXPECT_EQ(construction_error(p), "daq.calibration_file = " + other.string() +
                                       " is for driver ni_pcimio board pci-6229, not ni_pcimio "
                                       "pci-6221 on /dev/comedi0");
  std::filesystem::remove(other);
}

TEST_F(ComediDaqTest, HardwareCalibratedBoardUsesHardcalAndLoopsBack) {
  ASSERT_EQ(fakecomedi_set_board("comedi_test"), 0);
  DaqParams p = ni6221_params();
  p.calibration_file.clear();
  ComediDaq daq(p, AmplifiersParams{});
  EXPECT_EQ(daq.calibration_source(DaqChannel::kMotorOut), CalibrationSource::kHardcal);
  EXPECT_EQ(daq.calibration_file(), "");
  EXPECT_THAT(daq.describe(),
              HasSubstr("calibration: hardcal: the board is calibrated in hardware"));
  // The comedi_test driver returns the code of AO i on AI i.
  DaqOutputs applied;
  ASSERT_EQ(daq.write(DaqOutputs{3.6, -130.0}, applied), IoStatus::kOk);
  DaqInputs in;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_NEAR(in.v_theta_v, 1.5, kLsb10);
  EXPECT_NEAR(in.v_vib_v, -6.5, kLsb10);
  EXPECT_EQ(daq.last_codes().theta_in, daq.last_codes().motor_out);
}

TEST_F(ComediDaqTest, TheBoardDrivesTheBeamPlant) {
  ASSERT_EQ(fakecomedi_set_wiring("beam"), 0);
  constexpr double kTsMs = 10.0;
  ASSERT_EQ(fakecomedi_set_step_ms(kTsMs), 0);
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  // A constant 6 V at the motor: after the lag M00 / Bm (0.2 s) the hub turns at
  // k_u v / Bm, so V_theta rises at k_theta k_u v / Bm (the plant's motor-angle slope).
  constexpr double kMotorV = 6.0;
  const double slope_v_per_s = 0.3979 * 0.06 * kMotorV / 0.95;
  DaqInputs in;
  DaqOutputs applied;
  double v_at_1s = 0.0;
  double v_at_2s = 0.0;
  for (int k = 0; k <= 200; ++k) {
    ASSERT_NE(daq.read(in), IoStatus::kReadError);
    fakecomedi_plant_state truth{};
    fakecomedi_get_plant_state(&truth);
    ASSERT_EQ(truth.wired, 1);
    EXPECT_NEAR(truth.t_s, k * kTsMs * 1e-3, 1e-9);
    // What ComediDaq reads is the plant's sensor voltage, to the ADC's resolution.
    EXPECT_NEAR(in.v_theta_v, truth.v_theta_v, kLsb10);
    EXPECT_NEAR(in.v_vib_v, truth.v_vib_v, kLsb10);
    if (k == 100) v_at_1s = in.v_theta_v;
    if (k == 200) v_at_2s = in.v_theta_v;
    ASSERT_EQ(daq.write(DaqOutputs{kMotorV, 0.0}, applied), IoStatus::kOk);
    if (k == 0) {
      fakecomedi_get_plant_state(&truth);
      EXPECT_NEAR(truth.motor_v, 0.0, 1e-12);  // the write takes effect from the next step
    }
  }
  fakecomedi_plant_state truth{};
  fakecomedi_get_plant_state(&truth);
  // The motor sees the command through the AO error correction and the 2.4 V/V amplifier.
  EXPECT_NEAR(truth.motor_v, kMotorV, kMotorGain * kLsb10);
  // Slope over [1 s, 2 s], long after the 0.2 s lag: within 1 % (the beam's vibration rides on
  // the hub angle through the coupling; 0.14 % was measured).
  EXPECT_NEAR((v_at_2s - v_at_1s) / 1.0, slope_v_per_s, 0.01 * slope_v_per_s);
}

TEST_F(ComediDaqTest, ThePztDrivesTheStrainGauge) {
  ASSERT_EQ(fakecomedi_set_wiring("beam"), 0);
  ASSERT_EQ(fakecomedi_set_step_ms(10.0), 0);
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  DaqInputs in;
  DaqOutputs applied;
  double peak = 0.0;
  for (int k = 0; k < 100; ++k) {
    ASSERT_NE(daq.read(in), IoStatus::kReadError);
    peak = std::max(peak, std::abs(in.v_vib_v));
    ASSERT_EQ(daq.write(DaqOutputs{0.0, 150.0}, applied), IoStatus::kOk);
  }
  fakecomedi_plant_state truth{};
  fakecomedi_get_plant_state(&truth);
  EXPECT_NEAR(truth.pzt_v, 150.0, kPztGain * kLsb10);
  EXPECT_NEAR(truth.motor_v, 0.0, kMotorGain * kLsb10);
  // 150 V on the films bends the beam: the bridge output moves by many LSBs.
  EXPECT_GT(peak, 100.0 * kLsb10);
}

TEST_F(ComediDaqTest, TenThousandCyclesAllocateNothing) {
  ASSERT_TRUE(flexctl::test::allocation_counter_works());
  ASSERT_EQ(fakecomedi_set_wiring("beam"), 0);
  ASSERT_EQ(fakecomedi_set_step_ms(1.0), 0);
  ComediDaq daq(ni6221_params(), AmplifiersParams{});
  DaqInputs in;
  DaqOutputs applied;
  // Warm up once outside the counter (libcomedi's and the fake's first-use paths).
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  ASSERT_EQ(daq.write(DaqOutputs{0.5, 10.0}, applied), IoStatus::kOk);
  const flexctl::test::AllocationCounter counter;
  int failures = 0;
  for (int k = 0; k < 10000; ++k) {
    const IoStatus r = daq.read(in);
    const double u = (k % 200) < 100 ? 1.0 : -1.0;
    const IoStatus w = daq.write(DaqOutputs{u, 20.0 * u}, applied);
    failures += (r == IoStatus::kReadError || w != IoStatus::kOk) ? 1 : 0;
  }
  fakecomedi_inject_errno(FAKECOMEDI_READ, EIO, 0, 1);
  failures += daq.read(in) == IoStatus::kReadError ? 0 : 1;  // the error path allocates nothing too
  failures += daq.make_safe() == IoStatus::kOk ? 0 : 1;
  EXPECT_EQ(counter.count(), 0U);
  EXPECT_EQ(failures, 0);
}

}  // namespace
}  // namespace flexctl::hal
