// Presets, layering, --set and the to_yaml round trip of the configuration module.

#include "flexctl/config/config.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <tuple>
#include <variant>
#include <vector>

#include "config_test_util.hpp"
#include "fields.hpp"
#include "presets.hpp"

namespace flexctl::config {
namespace {

using test::file_request;
using test::ScratchDir;
using test::set_request;
using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Not;

Config load_preset(const std::string& name) {
  LoadRequest r;
  r.preset = name;
  return load(r);
}

/// Writes `to_yaml(c)` to a file and loads it back with nothing else in the request.
Config reload(const Config& c, const ScratchDir& dir, const std::string& name = "dump.yaml") {
  return load(file_request(dir.write(name, to_yaml(c))));
}

// ---- presets -----------------------------------------------------------------------------

TEST(ConfigPresets, NamesAreTheShippedFiles) {
  EXPECT_THAT(preset_names(), ElementsAre("lab-rig", "paper-simulation"));
}

TEST(ConfigPresets, BuiltInTextIsTheShippedFileByteForByte) {
  for (const detail::BuiltinPreset& p : detail::builtin_presets()) {
    SCOPED_TRACE(std::string(p.name));
    const std::string shipped =
        test::read_text(std::string(FLEXCTL_SOURCE_DIR) + "/config/presets/" + std::string(p.file));
    ASSERT_FALSE(shipped.empty());
    EXPECT_EQ(shipped, p.text);
  }
}

TEST(ConfigPresets, EveryFileStartsWithACommentBlockNamingItsSources) {
  for (const detail::BuiltinPreset& p : detail::builtin_presets()) {
    SCOPED_TRACE(std::string(p.name));
    const std::string_view text = p.text;
    EXPECT_TRUE(text.starts_with("# " + std::string(p.name)));
    // The block runs up to the first line that is not a comment.
    std::size_t comment_lines = 0;
    for (std::size_t at = 0; at < text.size() && text[at] == '#'; at = text.find('\n', at) + 1) {
      ++comment_lines;
    }
    constexpr std::size_t kMinCommentLines = 5;  // sources of the plant, DAQ and controller
    EXPECT_GE(comment_lines, kMinCommentLines);
    EXPECT_NE(text.find("Hassan"), std::string_view::npos);
    // The free choices are explained in the repository's own README, which the block names.
    EXPECT_NE(text.find("README"), std::string_view::npos);
  }
}

TEST(ConfigPresets, DefaultIsLabRig) {
  const Config c = load(LoadRequest{});
  EXPECT_EQ(c.preset, "lab-rig");
  EXPECT_THAT(detail::differences(c, load_preset("lab-rig")), IsEmpty());
}

TEST(ConfigPresets, PaperSimulationCarriesDesignSection3) {
  const Config c = load_preset("paper-simulation");
  EXPECT_EQ(c.preset, "paper-simulation");
  EXPECT_EQ(c.rig_name, "paper-simulation");
  EXPECT_EQ(c.plant.vibration_sensor, hal::VibrationSensor::kPvdf);
  EXPECT_EQ(c.plant.pvdf.start_m, 0.0);
  EXPECT_EQ(c.plant.pvdf.end_m, 0.5);
  EXPECT_EQ(c.plant.pvdf.capacitance_f, 2.7e-6);
  EXPECT_EQ(c.plant.modes, 4);
  EXPECT_EQ(c.plant.modal_damping, 0.01);
  EXPECT_EQ(c.plant.damping_model, hal::DampingModel::kCantilever);
  EXPECT_EQ(c.plant.pzt.stiffness, hal::PztStiffnessModel::kFull);
  ASSERT_EQ(c.plant.pzt.sites.size(), 2u);
  EXPECT_EQ(c.plant.pzt.sites[0].start_m, 0.075);
  EXPECT_EQ(c.plant.pzt.sites[1].start_m, 0.15);
  for (const hal::PztSite& s : c.plant.pzt.sites) {
    EXPECT_EQ(s.length_m, 0.025);
    EXPECT_EQ(s.films, 2);
    EXPECT_EQ(s.polarity, 1.0);
  }
  EXPECT_TRUE(c.daq.ideal);
  EXPECT_EQ(c.daq.backend, "sim");
  EXPECT_EQ(c.amplifiers.motor.gain_v_per_v, 1.0);
  EXPECT_EQ(c.amplifiers.motor.limit_v, 1e9);
  EXPECT_EQ(c.amplifiers.pzt.gain_v_per_v, 1.0);
  EXPECT_EQ(c.amplifiers.pzt.limit_v, 1e9);
  EXPECT_EQ(c.sim.noise.theta_v, 0.0);
  EXPECT_EQ(c.sim.noise.strain_v, 0.0);
  EXPECT_EQ(c.loop.period_ms, 10.0);
  EXPECT_EQ(c.sim.substep_ms, 1.0);
  EXPECT_EQ(c.loop.realtime, RealtimePolicy::kBestEffort);
  EXPECT_EQ(c.motion.setpoint_deg, 45.0);
  EXPECT_EQ(c.controller.prediction_horizon.theta, 10);
  EXPECT_EQ(c.controller.prediction_horizon.vibration, 16);
  EXPECT_EQ(c.controller.move_horizon.motor, 2);
  EXPECT_EQ(c.controller.move_horizon.pzt, 3);
  EXPECT_EQ(c.controller.pdt.shape, mpc::PdtShape::kFirstOrder);
  EXPECT_EQ(c.controller.pdt.theta_tau_s, 2.5);
  EXPECT_EQ(c.controller.pdt.vibration_tau_s, 0.0);
  EXPECT_EQ(c.controller.output_weight.theta, 1.0);
  EXPECT_EQ(c.controller.output_weight.vibration, 1.0);
  EXPECT_EQ(c.controller.move_suppression.motor, 0.1);
  EXPECT_EQ(c.controller.move_suppression.pzt, 0.1);
  EXPECT_EQ(c.controller.correction, mpc::Correction::kBias);
  EXPECT_FALSE(c.controller.constraints.enabled);
  EXPECT_EQ(c.controller.model_length_s, 30.0);
}

TEST(ConfigPresets, LabRigCarriesDesignSection7) {
  const Config c = load_preset("lab-rig");
  EXPECT_EQ(c.rig_name, "lab-rig");
  EXPECT_EQ(c.plant.vibration_sensor, hal::VibrationSensor::kStrainGauge);
  EXPECT_EQ(c.plant.strain_gauge.station_m, 0.05);
  EXPECT_EQ(c.plant.strain_gauge.gauge_factor, 2.1);
  EXPECT_EQ(c.plant.strain_gauge.bridge_excitation_v, 5.0);
  EXPECT_EQ(c.plant.strain_gauge.bridge_factor, 0.25);
  EXPECT_EQ(c.plant.strain_gauge.amplifier_gain, 2000.0);
  EXPECT_EQ(c.daq.resolution_bits, 16);
  EXPECT_FALSE(c.daq.ideal);
  EXPECT_EQ(c.daq.backend, "sim");
  EXPECT_EQ(c.daq.device, "/dev/comedi0");
  EXPECT_EQ(c.daq.theta_in.channel, 0);
  EXPECT_EQ(c.daq.strain_in.channel, 1);
  EXPECT_EQ(c.daq.motor_out.channel, 0);
  EXPECT_EQ(c.daq.pzt_out.channel, 1);
  for (const hal::AnalogChannel* ch :
       {&c.daq.theta_in, &c.daq.strain_in, &c.daq.motor_out, &c.daq.pzt_out}) {
    EXPECT_EQ(ch->min_v, -10.0);
    EXPECT_EQ(ch->max_v, 10.0);
  }
  EXPECT_EQ(c.amplifiers.motor.gain_v_per_v, 2.4);
  EXPECT_EQ(c.amplifiers.motor.limit_v, 24.0);
  EXPECT_EQ(c.amplifiers.pzt.gain_v_per_v, 20.0);
  EXPECT_EQ(c.amplifiers.pzt.limit_v, 200.0);
  EXPECT_EQ(c.sim.noise.theta_v, 0.0005);
  EXPECT_EQ(c.sim.noise.strain_v, 0.0005);
  EXPECT_EQ(c.sim.seed, 42u);
  EXPECT_EQ(c.loop.period_ms, 10.0);
  EXPECT_EQ(c.sim.substep_ms, 1.0);
  EXPECT_EQ(c.loop.realtime, RealtimePolicy::kBestEffort);
  EXPECT_EQ(c.motion.setpoint_deg, 45.0);
  EXPECT_EQ(c.controller.prediction_horizon.theta, 30);
  EXPECT_EQ(c.controller.prediction_horizon.vibration, 15);
  EXPECT_EQ(c.controller.move_horizon.motor, 3);
  EXPECT_EQ(c.controller.move_horizon.pzt, 2);
  EXPECT_EQ(c.controller.pdt.theta_tau_s, 2.5);
  EXPECT_EQ(c.controller.pdt.vibration_tau_s, 0.0);
  EXPECT_EQ(c.controller.output_weight.theta, 1.0);
  EXPECT_EQ(c.controller.output_weight.vibration, 0.003);
  EXPECT_EQ(c.controller.move_suppression.motor, 2.0);
  EXPECT_EQ(c.controller.move_suppression.pzt, 0.1);
  EXPECT_EQ(c.controller.correction, mpc::Correction::kObserver);
  EXPECT_EQ(c.controller.observer.disturbance_noise_v, 1e-4);
  EXPECT_EQ(c.controller.observer.input_noise_v, 1e-3);
  EXPECT_EQ(c.controller.observer.sensor_noise_v, 5e-4);
  const mpc::ConstraintParams& k = c.controller.constraints;
  EXPECT_TRUE(k.enabled);
  EXPECT_EQ(k.motor_rate_v, 24.0);
  EXPECT_EQ(k.pzt_rate_v, 200.0);
  EXPECT_EQ(k.theta_min_deg, -10.0);
  EXPECT_EQ(k.theta_max_deg, 100.0);
  EXPECT_EQ(k.vibration_limit_v, 9.0);
  EXPECT_EQ(k.soft_penalty, 1e4);
  EXPECT_EQ(k.max_iterations, 50);
  EXPECT_EQ(c.controller.model_length_s, 30.0);
}

/// Keys under `prefix` that hold the struct default in `c`.
std::vector<std::string> non_default_under(const Config& c, std::string_view prefix) {
  std::vector<std::string> out;
  for (const std::string& d : detail::differences(c, Config{})) {
    if (d.starts_with(prefix)) out.push_back(d);
  }
  return out;
}

TEST(ConfigPresets, ValuesThePresetsDoNotNameStayAtTheStructDefaults) {
  for (const std::string& name : preset_names()) {
    SCOPED_TRACE(name);
    const Config c = load_preset(name);
    // Tables 1-3 and the modules' own defaults are not restated by either preset.
    for (const char* prefix :
         {"plant.beam.", "plant.hub.", "plant.potentiometer.", "plant.gear.", "plant.pzt.",
          "plant.mode_normalisation", "supervisor.", "telemetry.", "identification.", "sim.fault.",
          "sim.motor_disturbance", "loop.priority", "loop.cpu", "loop.overrun_burst",
          "controller.scheme"}) {
      EXPECT_THAT(non_default_under(c, prefix), IsEmpty()) << prefix;
    }
  }
}

// ---- layering ----------------------------------------------------------------------------

TEST(ConfigLayering, PartialFileInheritsLabRigByDefault) {
  const ScratchDir dir;
  const Config c = load(file_request(dir.write("rig.yaml", "plant:\n  modes: 6\n")));
  const Config lab = load_preset("lab-rig");
  EXPECT_EQ(c.preset, "lab-rig");
  EXPECT_EQ(c.plant.modes, 6);
  const std::vector<std::string> diff = detail::differences(c, lab);
  ASSERT_EQ(diff.size(), 1u);
  EXPECT_THAT(diff[0], HasSubstr("plant.modes"));
}

TEST(ConfigLayering, PartialFileInheritsThePresetItNames) {
  const ScratchDir dir;
  const Config c = load(
      file_request(dir.write("sim.yaml", "preset: paper-simulation\ncontroller:\n  scheme: NC\n")));
  EXPECT_EQ(c.preset, "paper-simulation");
  EXPECT_EQ(c.controller.scheme, mpc::SchemeKind::kNC);
  EXPECT_TRUE(c.daq.ideal);
  EXPECT_EQ(c.controller.prediction_horizon.vibration, 16);
  EXPECT_EQ(detail::differences(c, load_preset("paper-simulation")).size(), 1u);
}

TEST(ConfigLayering, RequestPresetWinsOverTheFilesPreset) {
  const ScratchDir dir;
  LoadRequest r = file_request(dir.write("sim.yaml", "preset: paper-simulation\n"));
  r.preset = "lab-rig";
  const Config c = load(r);
  EXPECT_EQ(c.preset, "lab-rig");
  EXPECT_THAT(detail::differences(c, load_preset("lab-rig")), IsEmpty());
}

TEST(ConfigLayering, EmptyAndCommentOnlyFilesGiveThePreset) {
  const ScratchDir dir;
  const Config lab = load_preset("lab-rig");
  for (const char* text : {"", "\n\n", "# nothing here\n  # indented comment\n", "---\n", "{}\n"}) {
    SCOPED_TRACE(text);
    EXPECT_THAT(detail::differences(load(file_request(dir.write("e.yaml", text))), lab), IsEmpty());
  }
}

TEST(ConfigLayering, SectionWithEveryKeyCommentedOutIsEmpty) {
  const ScratchDir dir;
  const Config c = load(file_request(dir.write("s.yaml", "sim:\n  # seed: 7\nloop:\n")));
  EXPECT_THAT(detail::differences(c, load_preset("lab-rig")), IsEmpty());
}

TEST(ConfigLayering, DottedKeysInAFileEqualNestedOnes) {
  const ScratchDir dir;
  const Config dotted = load(file_request(dir.write(
      "d.yaml", "plant.beam.length_m: 0.9\ncontroller.move_suppression: {motor: 0.2}\n")));
  const Config nested = load(file_request(
      dir.write("n.yaml",
                "plant:\n  beam:\n    length_m: 0.9\ncontroller:\n  move_suppression:\n"
                "    motor: 0.2\n")));
  EXPECT_EQ(dotted.plant.beam.length_m, 0.9);
  EXPECT_EQ(dotted.controller.move_suppression.motor, 0.2);
  EXPECT_THAT(detail::differences(dotted, nested), IsEmpty());
}

TEST(ConfigLayering, OddLookingButValidYamlIsNotRefused) {
  // The pre-scan must not mistake text inside scalars and comments for structure.
  const ScratchDir dir;
  const std::string brackets(100, '[');
  const std::string text = "# " + brackets +
                           " a comment full of brackets {{{{\n"
                           "rig_name: it's Bob's rig, isn't it\n"
                           "daq:\n"
                           "  device: /dev/comedi0  # the card's node\n"
                           "  calibration_file: '" +
                           brackets +
                           " it''s quoted # not a comment'\n"
                           "sim:\n"
                           "  fault: {kind: nan,\n"
                           "          channel: strain}\n"
                           "controller:\n"
                           "  scheme: \"MP\"\n"
                           "  prediction_horizon:\n"
                           "    theta: 30\n"
                           "...\n";
  const Config c = load(file_request(dir.write("odd.yaml", text)));
  EXPECT_EQ(c.rig_name, "it's Bob's rig, isn't it");
  EXPECT_EQ(c.daq.device, "/dev/comedi0");
  EXPECT_EQ(c.daq.calibration_file, brackets + " it's quoted # not a comment");
  EXPECT_EQ(c.sim.fault.kind, hal::SimFaultKind::kNan);
  EXPECT_EQ(c.sim.fault.channel, hal::SimFaultChannel::kStrain);
  EXPECT_EQ(c.controller.scheme, mpc::SchemeKind::kMP);

  // A block scalar's text may be indented as deeply as it likes.
  std::string block = "rig_name: |\n";
  for (int i = 1; i <= 100; ++i) block += std::string(static_cast<std::size_t>(i), ' ') + "x\n";
  block += "plant:\n  modes: 5\n";
  const Config b = load(file_request(dir.write("block.yaml", block)));
  EXPECT_EQ(b.plant.modes, 5);
  EXPECT_TRUE(b.rig_name.starts_with("x\n x\n  x\n"));
}

TEST(ConfigLayering, LoadTextIsLoadOfTheSameFile) {
  const ScratchDir dir;
  const std::string text = "preset: paper-simulation\nplant:\n  modes: 3\n";
  LoadRequest r = file_request(dir.write("rig.yaml", text));
  r.overrides = {"motion.setpoint_deg=30"};
  EXPECT_THAT(detail::differences(load_text(r, text), load(r)), IsEmpty());
  // Refused with the message of the file, which names the file and the line.
  const std::string bad = "plant:\n  modes: 99\n";
  const LoadRequest bad_file = file_request(dir.write("bad.yaml", bad));
  const std::string from_file = test::load_error(bad_file);
  EXPECT_THAT(from_file, HasSubstr("bad.yaml:2"));
  try {
    (void)load_text(bad_file, bad);
    ADD_FAILURE() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.what(), from_file);
  }
  try {
    (void)load_text(LoadRequest{}, bad);
    ADD_FAILURE() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_THAT(e.what(), HasSubstr("(config text:2)"));
  }
}

TEST(ConfigLayering, SetComesAfterTheFileAndAppliesInOrder) {
  const ScratchDir dir;
  LoadRequest r =
      file_request(dir.write("rig.yaml", "plant:\n  modes: 6\n  modal_damping: 0.02\n"));
  r.overrides = {"plant.modes=7", "plant.modes=8", "sim.seed=9"};
  const Config c = load(r);
  EXPECT_EQ(c.plant.modes, 8);
  EXPECT_EQ(c.plant.modal_damping, 0.02);
  EXPECT_EQ(c.sim.seed, 9u);
}

TEST(ConfigLayering, SetMayFixWhatTheFileLeftInconsistent) {
  // Cross-field checks run once, on the merged result.
  const ScratchDir dir;
  LoadRequest r = file_request(dir.write("rig.yaml", "controller:\n  move_horizon: {motor: 40}\n"));
  r.overrides = {"controller.prediction_horizon.theta=50"};
  EXPECT_EQ(load(r).controller.move_horizon.motor, 40);
}

// ---- --set -------------------------------------------------------------------------------

// ---- sample counts given in seconds --------------------------------------------------------

TEST(ConfigSeconds, HorizonsInSecondsMeanTheSameTimeAtEveryPeriod) {
  const ScratchDir dir;
  const std::string rig =
      dir.write("rig.yaml",
                "controller:\n  prediction_horizon: {theta_s: 0.3, vibration_s: 0.15}\n"
                "  move_horizon: {motor_s: 0.03, pzt_s: 0.02}\n");
  for (const auto& [period, p_theta, p_vib, nu_m, nu_p] :
       {std::tuple{10.0, 30, 15, 3, 2}, std::tuple{1.0, 300, 150, 30, 20},
        std::tuple{5.0, 60, 30, 6, 4}}) {
    LoadRequest r = file_request(rig);
    r.overrides = {"loop.period_ms=" + detail::format_real(period)};
    const Config c = load(r);
    EXPECT_EQ(c.controller.prediction_horizon.theta, p_theta) << period;
    EXPECT_EQ(c.controller.prediction_horizon.vibration, p_vib) << period;
    EXPECT_EQ(c.controller.move_horizon.motor, nu_m) << period;
    EXPECT_EQ(c.controller.move_horizon.pzt, nu_p) << period;
    // config show writes the seconds back, not the samples they gave at this period.
    const std::string yaml = to_yaml(c);
    EXPECT_NE(yaml.find("\n  prediction_horizon:\n    theta_s: 0.3  # "), std::string::npos);
    EXPECT_THAT(detail::differences(c, reload(c, dir)), IsEmpty());
  }
}

TEST(ConfigSeconds, OneSourceSetsOneKeyOfAPairAndALaterLayerReplacesIt) {
  const ScratchDir dir;
  const std::string both = dir.write(
      "both.yaml", "controller:\n  prediction_horizon:\n    theta: 30\n    theta_s: 0.3\n");
  EXPECT_THAT(test::load_error(file_request(both)),
              AllOf(HasSubstr("set one of controller.prediction_horizon.theta [samples] and "
                              "controller.prediction_horizon.theta_s [s], not both"),
                    HasSubstr("both.yaml:4")));
  // The file's seconds replace lab-rig's samples; a later --set of the samples replaces those.
  LoadRequest r =
      file_request(dir.write("s.yaml", "controller:\n  prediction_horizon: {theta_s: 0.5}\n"));
  EXPECT_EQ(load(r).controller.prediction_horizon.theta, 50);
  r.overrides = {"controller.prediction_horizon.theta=12"};
  const Config c = load(r);
  EXPECT_EQ(c.controller.prediction_horizon.theta, 12);
  EXPECT_EQ(c.controller.prediction_horizon.theta_s, 0.0);
}

TEST(ConfigSeconds, ACountOutOfRangeAtThisPeriodNamesBothKeysAndThePeriod) {
  EXPECT_THAT(test::load_error(set_request({"controller.move_horizon.motor_s=0.004"})),
              AllOf(HasSubstr("controller.move_horizon.motor_s (0.004 s) is 0 samples of "
                              "loop.period_ms (10)"),
                    HasSubstr("controller.move_horizon.motor must be in 1..1000"),
                    HasSubstr("--set controller.move_horizon.motor_s=0.004")));
  // The resolved counts go through the cross-key rules like any other: nu <= P.
  EXPECT_THAT(test::load_error(set_request({"controller.move_horizon.motor_s=0.5"})),
              HasSubstr("controller.move_horizon.motor (50) must be <= "
                        "controller.prediction_horizon.theta (30)"));
}

TEST(ConfigSet, NestedScalarsOfEveryType) {
  const Config c =
      load(set_request({"plant.hub.viscous_friction_nm_s_per_rad=1.25", "loop.priority=90",
                        "sim.seed=18446744073709551615", "controller.constraints.enabled=false",
                        "controller.scheme=MIMO", "daq.device=/dev/comedi1",
                        "rig_name=bench 2 (spare)", "controller.correction=observer"}));
  EXPECT_EQ(c.plant.hub.viscous_friction_nm_s_per_rad, 1.25);
  EXPECT_EQ(c.loop.priority, 90);
  EXPECT_EQ(c.sim.seed, std::numeric_limits<std::uint64_t>::max());
  EXPECT_FALSE(c.controller.constraints.enabled);
  EXPECT_EQ(c.controller.scheme, mpc::SchemeKind::kMIMO);
  EXPECT_EQ(c.daq.device, "/dev/comedi1");
  EXPECT_EQ(c.rig_name, "bench 2 (spare)");
  EXPECT_EQ(c.controller.correction, mpc::Correction::kObserver);
}

TEST(ConfigSet, QuotedStringsAndEmptyString) {
  const Config c = load(set_request({R"(rig_name="a: b # c")", R"(daq.calibration_file="")"}));
  EXPECT_EQ(c.rig_name, "a: b # c");
  EXPECT_EQ(c.daq.calibration_file, "");
}

TEST(ConfigSet, SectionTakesAFlowMapping) {
  const Config c = load(set_request({"plant.beam={length_m: 1.2, width_m: 0.04}"}));
  EXPECT_EQ(c.plant.beam.length_m, 1.2);
  EXPECT_EQ(c.plant.beam.width_m, 0.04);
  EXPECT_EQ(c.plant.beam.thickness_m, hal::BeamParams{}.thickness_m);
}

TEST(ConfigSet, ReplacesTheSiteList) {
  const Config c = load(
      set_request({"plant.pzt.sites=[{start_m: 0.08, length_m: 0.025, films: 2, polarity: 1}]"}));
  ASSERT_EQ(c.plant.pzt.sites.size(), 1u);
  EXPECT_EQ(c.plant.pzt.sites[0].start_m, 0.08);
  EXPECT_EQ(c.plant.pzt.sites[0].length_m, 0.025);
  EXPECT_EQ(c.plant.pzt.sites[0].films, 2);
  EXPECT_EQ(c.plant.pzt.sites[0].polarity, 1.0);
  EXPECT_TRUE(load(set_request({"plant.pzt.sites=[]"})).plant.pzt.sites.empty());
}

TEST(ConfigSet, SetsOneElementOfTheSiteList) {
  const Config c = load(set_request({"plant.pzt.sites.1.start_m=0.2", "plant.pzt.sites.0.films=1",
                                     "plant.pzt.sites.1={polarity: -1, length_m: 0.03}"}));
  ASSERT_EQ(c.plant.pzt.sites.size(), 2u);
  EXPECT_EQ(c.plant.pzt.sites[0].start_m, 0.075);
  EXPECT_EQ(c.plant.pzt.sites[0].films, 1);
  EXPECT_EQ(c.plant.pzt.sites[1].start_m, 0.2);
  EXPECT_EQ(c.plant.pzt.sites[1].length_m, 0.03);
  EXPECT_EQ(c.plant.pzt.sites[1].polarity, -1.0);
}

TEST(ConfigSet, ElementEditAfterListReplacementInTheSameRun) {
  const Config c =
      load(set_request({"plant.pzt.sites=[{start_m: 0.3, length_m: 0.02, films: 1, polarity: 1}]",
                        "plant.pzt.sites.0.start_m=0.4"}));
  ASSERT_EQ(c.plant.pzt.sites.size(), 1u);
  EXPECT_EQ(c.plant.pzt.sites[0].start_m, 0.4);
}

TEST(ConfigSet, SpacesAroundTheKeyAreIgnored) {
  EXPECT_EQ(load(set_request({"  plant.modes =5"})).plant.modes, 5);
}

// ---- to_yaml and the round trip ----------------------------------------------------------

TEST(ConfigRoundTrip, BothPresets) {
  const ScratchDir dir;
  for (const std::string& name : preset_names()) {
    SCOPED_TRACE(name);
    const Config c = load_preset(name);
    const Config back = reload(c, dir);
    EXPECT_THAT(detail::differences(c, back), IsEmpty());
    EXPECT_EQ(to_yaml(back), to_yaml(c));
  }
}

TEST(ConfigRoundTrip, ConfigWithOverridesAndAwkwardValues) {
  const ScratchDir dir;
  const Config c = load(
      set_request({"plant.beam.length_m=0.30000000000000004",  // 0.1 + 0.2: needs all 17 digits
                   "plant.modal_damping=0.0033333333333333335", "sim.motor_disturbance_v=-1.5e-300",
                   "sim.motor_disturbance_start_s=4.9e-324",  // smallest subnormal
                   "daq.theta_in.max_v=1.7976931348623157e308", "sim.seed=18446744073709551615",
                   "plant.pzt.sites=[{start_m: 0.01, length_m: 0.02, films: 1, polarity: -1},"
                   " {start_m: 0.1, length_m: 0.05, films: 2, polarity: 1},"
                   " {start_m: 0.2, length_m: 0.01, films: 1, polarity: 1}]",
                   R"(rig_name="quote \" backslash \\ tab \t newline \n hash # colon: )"
                   R"(ünïcødé")",
                   "daq.calibration_file=/var/lib/flexctl/cal 1.txt", "controller.scheme=PC",
                   "plant.vibration_sensor=pvdf", "plant.pvdf.end_m=0.25"},
                  "paper-simulation"));
  const Config back = reload(c, dir);
  EXPECT_THAT(detail::differences(c, back), IsEmpty());
  EXPECT_EQ(to_yaml(back), to_yaml(c));
  EXPECT_EQ(back.plant.beam.length_m, 0.1 + 0.2);
  EXPECT_EQ(back.rig_name, "quote \" backslash \\ tab \t newline \n hash # colon: ünïcødé");
}

// The fingerprint follows the configuration, not where it came from: a configuration read back
// from its own YAML has the same one, and any changed value another.
TEST(ConfigRoundTrip, FingerprintIsEqualForEqualConfigurationsOnly) {
  const ScratchDir dir;
  const Config c = load_preset("paper-simulation");
  EXPECT_EQ(fingerprint(reload(c, dir)), fingerprint(c));
  EXPECT_THAT(fingerprint(c), ::testing::MatchesRegex("fnv1a64:[0-9a-f]{16}"));
  Config other = c;
  other.sim.seed += 1;
  EXPECT_NE(fingerprint(other), fingerprint(c));
  EXPECT_NE(fingerprint(load_preset("lab-rig")), fingerprint(c));
}

TEST(ConfigRoundTrip, EmptySiteList) {
  const ScratchDir dir;
  const Config c = load(set_request({"plant.pzt.sites=[]"}));
  EXPECT_THAT(to_yaml(c), HasSubstr("    sites: []  # "));
  EXPECT_TRUE(reload(c, dir).plant.pzt.sites.empty());
}

/// Values to try for one field, each valid on its own and different from the current one. The
/// first real candidate differs in the 12th digit, so a lossy number format would fail.
std::vector<Config> variants(const Config& base, const detail::ConfigField& field) {
  std::vector<Config> out;
  const auto with = [&](auto&& change) {
    Config c = base;
    change(c);
    out.push_back(std::move(c));
  };
  std::visit(
      [&](const auto& ref) {
        using Ref = std::decay_t<decltype(ref)>;
        Config probe = base;
        if constexpr (std::is_same_v<Ref, detail::RealRef<Config>>) {
          const double v = ref.ref(probe);
          if (ref.range.sign_only) {
            with([&](Config& c) { ref.ref(c) = -v; });
            return;
          }
          for (const double x :
               {v * (1.0 + 1e-12), v * (1.0 - 1e-12), v + 0.1, v - 0.1, 1e-3, 0.5}) {
            const bool lo = ref.range.min_open ? x > ref.range.min : x >= ref.range.min;
            const bool hi = ref.range.max_open ? x < ref.range.max : x <= ref.range.max;
            if (x != v && lo && hi) with([&](Config& c) { ref.ref(c) = x; });
          }
        } else if constexpr (std::is_same_v<Ref, detail::IntRef<Config>>) {
          const int v = ref.ref(probe);
          for (const int d : {1, -1, 2, -2}) {
            if (v + d >= ref.range.min && v + d <= ref.range.max) {
              with([&](Config& c) { ref.ref(c) = v + d; });
            }
          }
        } else if constexpr (std::is_same_v<Ref, detail::U64Ref<Config>>) {
          with([&](Config& c) { ref.ref(c) = std::numeric_limits<std::uint64_t>::max(); });
          with([&](Config& c) { ref.ref(c) = 0; });
        } else if constexpr (std::is_same_v<Ref, detail::BoolRef<Config>>) {
          with([&](Config& c) { ref.ref(c) = !ref.ref(c); });
        } else if constexpr (std::is_same_v<Ref, detail::StringRef<Config>>) {
          const std::string v = ref.ref(probe);
          if (ref.choices != nullptr) {
            for (const std::string_view choice : ref.choices()) {
              if (choice != v) with([&](Config& c) { ref.ref(c) = std::string(choice); });
            }
          } else {
            with([&](Config& c) { ref.ref(c) = "x \"y\" \\ #z: \t\xc3\xa9"; });
          }
        } else if constexpr (std::is_same_v<Ref, detail::EnumRef<Config>>) {
          const int v = ref.get(probe);
          for (std::size_t i = 0; i < ref.names.size(); ++i) {
            if (static_cast<int>(i) != v) {
              with([&](Config& c) { ref.set(c, static_cast<int>(i)); });
            }
          }
        } else {
          with([&](Config& c) { ref.ref(c).push_back(hal::PztSite{0.3, 0.02, 1, -1.0}); });
          with([&](Config& c) { ref.ref(c).pop_back(); });
        }
      },
      field.ref);
  return out;
}

TEST(ConfigRoundTrip, EveryKeyAddressesItsOwnMemberAndRoundTripsExactly) {
  const ScratchDir dir;
  // lab-rig: every key has a candidate its cross-field checks accept (paper-simulation's ideal
  // DAQ, for one, refuses the only other backend).
  const Config base = load_preset("lab-rig");
  {
    for (const detail::ConfigField& field : detail::config_fields()) {
      SCOPED_TRACE(std::string(field.path));
      const std::vector<Config> tries = variants(base, field);
      ASSERT_FALSE(tries.empty());
      int loaded = 0;
      std::string last_error;
      for (const Config& changed : tries) {
        // Exactly this key differs: a descriptor aimed at the wrong member shows up here.
        const std::vector<std::string> diff = detail::differences(base, changed);
        ASSERT_EQ(diff.size(), 1u);
        EXPECT_TRUE(diff[0].starts_with(field.path)) << diff[0];
        try {
          Config expected = changed;
          // A seconds key comes back with its samples key resolved at the period.
          if (const detail::SecondsAlternative* alt = detail::seconds_alternative_of(field.path);
              alt != nullptr && alt->seconds == field.path) {
            const auto& samples =
                std::get<detail::IntRef<Config>>(detail::find_field(alt->samples)->ref);
            const auto& seconds = std::get<detail::RealRef<Config>>(field.ref);
            samples.ref(expected) = static_cast<int>(
                std::lround(seconds.ref(expected) * 1000.0 / expected.loop.period_ms));
          }
          const Config back = reload(changed, dir);
          EXPECT_THAT(detail::differences(expected, back), IsEmpty());
          ++loaded;
        } catch (const ConfigError& e) {
          last_error = e.what();  // a cross-field check refused this candidate; try the next
        }
      }
      EXPECT_GT(loaded, 0) << last_error;
      if (std::holds_alternative<detail::EnumRef<Config>>(field.ref)) {
        EXPECT_EQ(loaded, static_cast<int>(tries.size())) << "every enumerator must load";
      }
    }
  }
}

TEST(ConfigToYaml, EveryKeyIsWrittenOnceWithAComment) {
  const Config c = load_preset("lab-rig");
  const std::string yaml = to_yaml(c);
  for (const detail::ConfigField& field : detail::config_fields()) {
    SCOPED_TRACE(std::string(field.path));
    // Of a samples / seconds pair only the key in use: lab-rig gives its horizons in samples.
    if (const detail::SecondsAlternative* alt = detail::seconds_alternative_of(field.path);
        alt != nullptr && alt->seconds == field.path) {
      EXPECT_THAT(
          yaml,
          Not(HasSubstr(" " + std::string(field.path.substr(field.path.rfind('.') + 1)) + ":")));
      continue;
    }
    // Walk down the section headers to the key's own line.
    std::string_view rest = field.path;
    std::size_t at = 0;
    std::size_t depth = 0;
    while (true) {
      const std::size_t dot = rest.find('.');
      const std::string line_start =
          "\n" + std::string(2 * depth, ' ') + std::string(rest.substr(0, dot)) + ":";
      at = yaml.find(line_start, at);
      ASSERT_NE(at, std::string::npos) << line_start;
      ++at;
      if (dot == std::string_view::npos) break;
      rest.remove_prefix(dot + 1);
      ++depth;
    }
    const std::string line = yaml.substr(at, yaml.find('\n', at) - at);
    EXPECT_THAT(line, HasSubstr("  # " + std::string(field.doc)));
    if (!field.unit.empty()) {
      EXPECT_THAT(line, HasSubstr("[" + std::string(field.unit) + "]"));
    }
  }
  EXPECT_THAT(yaml, HasSubstr("\n      - start_m: 0.075  # r_s, distance from the hub [m]; >= 0\n"
                              "        length_m: 0.025  # r_e - r_s [m]; > 0\n"));
  EXPECT_THAT(yaml, HasSubstr("\ncontroller:\n  scheme: MP  # "));
  EXPECT_THAT(yaml, HasSubstr("\n    youngs_modulus_pa: 6.9e10  # "));
  EXPECT_THAT(yaml, HasSubstr("\n  seed: 42  # "));
}

TEST(ConfigToYaml, PrintsShortestExactNumbers) {
  EXPECT_EQ(detail::format_real(0.1), "0.1");
  EXPECT_EQ(detail::format_real(1e9), "1e9");
  EXPECT_EQ(detail::format_real(5e-4), "5e-4");
  EXPECT_EQ(detail::format_real(2.7e-6), "2.7e-6");
  EXPECT_EQ(detail::format_real(10.0), "10");
  EXPECT_EQ(detail::format_real(-0.0), "-0");
  EXPECT_EQ(detail::format_real(0.1 + 0.2), "0.30000000000000004");
}

// ---- the key table -----------------------------------------------------------------------

TEST(ConfigKeys, TheKeyListIsTheDocumentedOne) {
  // Scripts rely on these names (the README and the JSON outputs); a rename must be deliberate.
  const std::vector<std::string> expected = {
      "preset",
      "rig_name",
      "plant.beam.density_kg_m3",
      "plant.beam.youngs_modulus_pa",
      "plant.beam.length_m",
      "plant.beam.width_m",
      "plant.beam.thickness_m",
      "plant.hub.inertia_kg_m2",
      "plant.hub.viscous_friction_nm_s_per_rad",
      "plant.hub.torque_constant_nm_per_v",
      "plant.potentiometer.gain_v_per_rad",
      "plant.modes",
      "plant.modal_damping",
      "plant.damping_model",
      "plant.mode_normalisation",
      "plant.pzt.d31_m_per_v",
      "plant.pzt.youngs_modulus_pa",
      "plant.pzt.width_m",
      "plant.pzt.thickness_m",
      "plant.pzt.capacitance_f",
      "plant.pzt.stiffness",
      "plant.pzt.sites",
      "plant.pvdf.d31_m_per_v",
      "plant.pvdf.youngs_modulus_pa",
      "plant.pvdf.width_m",
      "plant.pvdf.thickness_m",
      "plant.pvdf.capacitance_f",
      "plant.pvdf.start_m",
      "plant.pvdf.end_m",
      "plant.pvdf.polarity",
      "plant.strain_gauge.station_m",
      "plant.strain_gauge.gauge_factor",
      "plant.strain_gauge.bridge_excitation_v",
      "plant.strain_gauge.bridge_factor",
      "plant.strain_gauge.amplifier_gain",
      "plant.vibration_sensor",
      "plant.gear.backlash_rad",
      "plant.gear.coulomb_friction_nm",
      "plant.gear.motor_inertia_kg_m2",
      "plant.gear.contact_stiffness_nm_per_rad",
      "amplifiers.motor.gain_v_per_v",
      "amplifiers.motor.limit_v",
      "amplifiers.pzt.gain_v_per_v",
      "amplifiers.pzt.limit_v",
      "daq.backend",
      "daq.resolution_bits",
      "daq.ideal",
      "daq.theta_in.channel",
      "daq.theta_in.min_v",
      "daq.theta_in.max_v",
      "daq.strain_in.channel",
      "daq.strain_in.min_v",
      "daq.strain_in.max_v",
      "daq.motor_out.channel",
      "daq.motor_out.min_v",
      "daq.motor_out.max_v",
      "daq.pzt_out.channel",
      "daq.pzt_out.min_v",
      "daq.pzt_out.max_v",
      "daq.device",
      "daq.calibration_file",
      "sim.substep_ms",
      "sim.seed",
      "sim.noise.theta_v",
      "sim.noise.strain_v",
      "sim.motor_disturbance_v",
      "sim.motor_disturbance_start_s",
      "sim.fault.kind",
      "sim.fault.channel",
      "sim.fault.at_s",
      "sim.fault.slow_read_ms",
      "loop.period_ms",
      "loop.realtime",
      "loop.priority",
      "loop.cpu",
      "loop.overrun_burst",
      "motion.setpoint_deg",
      "controller.scheme",
      "controller.model_length_s",
      "controller.prediction_horizon.theta",
      "controller.prediction_horizon.theta_s",
      "controller.prediction_horizon.vibration",
      "controller.prediction_horizon.vibration_s",
      "controller.move_horizon.motor",
      "controller.move_horizon.motor_s",
      "controller.move_horizon.pzt",
      "controller.move_horizon.pzt_s",
      "controller.pdt.shape",
      "controller.pdt.theta_tau_s",
      "controller.pdt.vibration_tau_s",
      "controller.output_weight.theta",
      "controller.output_weight.vibration",
      "controller.move_suppression.motor",
      "controller.move_suppression.pzt",
      "controller.correction",
      "controller.observer.disturbance_noise_v",
      "controller.observer.input_noise_v",
      "controller.observer.sensor_noise_v",
      "controller.constraints.enabled",
      "controller.constraints.motor_rate_v",
      "controller.constraints.pzt_rate_v",
      "controller.constraints.theta_min_deg",
      "controller.constraints.theta_max_deg",
      "controller.constraints.vibration_limit_v",
      "controller.constraints.soft_penalty",
      "controller.constraints.max_iterations",
      "supervisor.theta_limit_deg",
      "supervisor.vibration_limit_v",
      "supervisor.stuck_samples",
      "supervisor.qp_iteration_limit_burst",
      "supervisor.history_cycles",
      "telemetry.ring_capacity",
      "telemetry.keep_runs",
      "telemetry.keep_bytes",
      "identification.motor_amplitude_v",
      "identification.pzt_amplitude_v",
      "identification.motor_pulse_s",
      "identification.hold_s",
      "identification.rest_s",
      "identification.repeats",
      "identification.travel_limit_deg",
      "identification.prbs",
  };
  std::vector<std::string> actual;
  for (const detail::ConfigField& f : detail::config_fields()) actual.emplace_back(f.path);
  EXPECT_EQ(actual, expected);
  std::vector<std::string> site;
  for (const detail::SiteField& f : detail::site_fields()) site.emplace_back(f.path);
  EXPECT_THAT(site, ElementsAre("start_m", "length_m", "films", "polarity"));
}

TEST(ConfigKeys, EnumNamesAreTheDocumentedSpellings) {
  const auto names_of = [](std::string_view path) {
    const detail::ConfigField* f = detail::find_field(path);
    EXPECT_NE(f, nullptr) << path;
    std::vector<std::string> out;
    if (f == nullptr) return out;
    if (const auto* e = std::get_if<detail::EnumRef<Config>>(&f->ref)) {
      out.assign(e->names.begin(), e->names.end());
    } else if (const auto* s = std::get_if<detail::StringRef<Config>>(&f->ref)) {
      if (s->choices != nullptr) out.assign(s->choices().begin(), s->choices().end());
    }
    return out;
  };
  EXPECT_THAT(names_of("controller.scheme"), ElementsAre("NC", "MC", "PC", "MP", "MIMO"));
  EXPECT_THAT(names_of("controller.pdt.shape"), ElementsAre("first_order", "critically_damped"));
  EXPECT_THAT(names_of("controller.correction"), ElementsAre("bias", "slope", "observer"));
  EXPECT_THAT(names_of("plant.damping_model"),
              ElementsAre("cantilever", "cantilever_with_films", "coupled"));
  EXPECT_THAT(names_of("plant.mode_normalisation"), ElementsAre("unit_tip", "unit_mass"));
  EXPECT_THAT(names_of("plant.pzt.stiffness"), ElementsAre("full", "diagonal"));
  EXPECT_THAT(names_of("plant.vibration_sensor"), ElementsAre("pvdf", "strain_gauge"));
  EXPECT_THAT(names_of("loop.realtime"), ElementsAre("enforce", "best_effort"));
  EXPECT_THAT(names_of("sim.fault.kind"), ElementsAre("none", "stuck", "rail", "nan", "read_error",
                                                      "write_error", "slow_read"));
  EXPECT_THAT(names_of("sim.fault.channel"), ElementsAre("theta", "strain"));
  EXPECT_THAT(names_of("daq.backend"), ElementsAre("sim", "comedi"));
  // The enumerator each name maps to, spot-checked through the loader.
  const Config c =
      load(set_request({"controller.scheme=PC", "sim.fault.kind=write_error",
                        "loop.realtime=enforce", "controller.pdt.shape=critically_damped"}));
  EXPECT_EQ(c.controller.scheme, mpc::SchemeKind::kPC);
  EXPECT_EQ(c.sim.fault.kind, hal::SimFaultKind::kWriteError);
  EXPECT_EQ(c.loop.realtime, RealtimePolicy::kEnforce);
  EXPECT_EQ(c.controller.pdt.shape, mpc::PdtShape::kCriticallyDamped);
}

TEST(ConfigKeys, SuggestionsFindTyposAndAbbreviations) {
  const std::vector<std::string> words = {"length_m", "width_m", "thickness_m"};
  EXPECT_EQ(detail::closest("lenght_m", words), "length_m");
  EXPECT_EQ(detail::closest("Width_M", words), "width_m");
  EXPECT_EQ(detail::closest("thick", words), "thickness_m");
  EXPECT_EQ(detail::closest("density", words), "");
  EXPECT_EQ(detail::edit_distance("kitten", "sitting"), 3u);
}

}  // namespace
}  // namespace flexctl::config
