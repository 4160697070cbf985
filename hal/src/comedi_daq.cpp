#include "flexctl/hal/comedi_daq.hpp"

#include <comedilib.h>
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "text.hpp"

namespace flexctl::hal {

using detail::num;

std::string_view to_string(CalibrationSource s) noexcept {
  switch (s) {
    case CalibrationSource::kSoftcal:
      return "softcal";
    case CalibrationSource::kHardcal:
      return "hardcal";
  }
  return "unknown";
}

namespace {

// Configured range limits and a board range "match" within this: krange limits are integer
// micro-units, so a config value written with any sane number of decimals is within 1 uV.
constexpr double kRangeMatchToleranceV = 1e-6;

constexpr std::array<const char*, 4> kKeys = {"daq.theta_in", "daq.strain_in", "daq.motor_out",
                                              "daq.pzt_out"};
constexpr std::size_t kTheta = 0;
constexpr std::size_t kStrain = 1;
constexpr std::size_t kMotor = 2;
constexpr std::size_t kPzt = 3;

std::string comedi_error() { return comedi_strerror(comedi_errno()); }

[[noreturn]] void fail(const std::string& what) { throw std::runtime_error(what); }

const char* subdevice_type_name(int type) noexcept {
  switch (type) {
    case COMEDI_SUBD_UNUSED:
      return "unused";
    case COMEDI_SUBD_AI:
      return "ai";
    case COMEDI_SUBD_AO:
      return "ao";
    case COMEDI_SUBD_DI:
      return "di";
    case COMEDI_SUBD_DO:
      return "do";
    case COMEDI_SUBD_DIO:
      return "dio";
    case COMEDI_SUBD_COUNTER:
      return "counter";
    case COMEDI_SUBD_TIMER:
      return "timer";
    case COMEDI_SUBD_MEMORY:
      return "memory";
    case COMEDI_SUBD_CALIB:
      return "calib";
    case COMEDI_SUBD_PROC:
      return "proc";
    case COMEDI_SUBD_SERIAL:
      return "serial";
    case COMEDI_SUBD_PWM:
      return "pwm";
    default:
      return "other";
  }
}

std::string range_text(const comedi_range& r) {
  std::string unit;
  switch (RF_UNIT(r.unit)) {
    case UNIT_volt:
      unit = " V";
      break;
    case UNIT_mA:
      unit = " mA";
      break;
    default:
      break;
  }
  if ((r.unit & RF_EXTERNAL) != 0) unit += " (external reference)";
  return "[" + num(r.min) + ", " + num(r.max) + "]" + unit;
}

std::string ranges_text(comedi_t* dev, unsigned subdevice, unsigned channel) {
  std::string out;
  const int n = comedi_get_n_ranges(dev, subdevice, channel);
  for (int i = 0; i < n; ++i) {
    const comedi_range* r = comedi_get_range(dev, subdevice, channel, static_cast<unsigned>(i));
    if (r == nullptr) continue;
    if (!out.empty()) out += ", ";
    out += range_text(*r);
  }
  return out.empty() ? "none" : out;
}

// sum c_i (x - origin)^i, as comedi_to_physical / comedi_from_physical evaluate it, but in
// double so that out-of-range results can be clamped before becoming an unsigned code.
double evaluate(const comedi_polynomial_t& p, double x) noexcept {
  double value = 0.0;
  double term = 1.0;
  for (unsigned i = 0; i <= p.order; ++i) {
    value += p.coefficients[i] * term;
    term *= x - p.expansion_origin;
  }
  return value;
}

bool valid_polynomial(const comedi_polynomial_t& p) noexcept {
  if (p.order >= COMEDI_MAX_NUM_POLYNOMIAL_COEFFICIENTS) return false;
  for (unsigned i = 0; i <= p.order; ++i) {
    if (!std::isfinite(p.coefficients[i])) return false;
  }
  return std::isfinite(p.expansion_origin);
}

// Owns a parsed calibration file.
struct CalibrationFile {
  comedi_calibration_t* cal = nullptr;
  CalibrationFile() = default;
  CalibrationFile(const CalibrationFile&) = delete;
  CalibrationFile& operator=(const CalibrationFile&) = delete;
  ~CalibrationFile() {
    if (cal != nullptr) comedi_cleanup_calibration(cal);
  }
};

}  // namespace

struct ComediDaq::Impl {
  struct Channel {
    const char* key = "";
    bool output = false;
    unsigned subdevice = 0;
    unsigned channel = 0;
    unsigned range = 0;
    double min_v = 0.0;
    double max_v = 0.0;
    lsampl_t maxdata = 0;
    CalibrationSource source = CalibrationSource::kHardcal;
    comedi_polynomial_t to_phys{};    // code -> volts
    comedi_polynomial_t from_phys{};  // volts -> code (outputs only)
  };

  std::string path;
  comedi_t* dev = nullptr;
  unsigned ai = 0;
  unsigned ao = 0;
  bool ai_locked = false;
  bool ao_locked = false;
  std::array<Channel, 4> ch;
  std::string calibration_file;  // the file the softcal polynomials came from
  std::string calibration_note;  // why no softcal was used, when none was

  // The per-sample instructions, READ theta, READ strain, WRITE motor, WRITE pzt, with their
  // data preallocated here; read_list and write_list are its two halves.
  std::array<comedi_insn, 4> insns{};
  std::array<lsampl_t, 4> data{};
  comedi_insnlist read_list{};
  comedi_insnlist write_list{};
  std::array<lsampl_t, 2> last_read{};
  int last_errno = 0;

  Impl() = default;
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;
  ~Impl() {
    if (dev == nullptr) return;
    if (ao_locked) comedi_unlock(dev, ao);
    if (ai_locked) comedi_unlock(dev, ai);
    comedi_close(dev);  // also releases the flock
  }

  std::string board() const { return comedi_get_board_name(dev); }
  std::string driver() const { return comedi_get_driver_name(dev); }

  void open(const std::string& device) {
    path = device;
    dev = comedi_open(device.c_str());
    if (dev == nullptr) fail("cannot open DAQ device " + device + ": " + comedi_error());
    // comedi_open() does not set O_CLOEXEC: children of the daemon must not inherit the card.
    const int fd = comedi_fileno(dev);
    const int fd_flags = fcntl(fd, F_GETFD);
    if (fd_flags >= 0) fcntl(fd, F_SETFD, fd_flags | FD_CLOEXEC);
    // comedi_lock() alone is per open file: the flock also covers a tool that only opens the
    // device, and gives a clear "in use" before anything else is checked.
    if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
      const int e = errno;
      if (e == EWOULDBLOCK) {
        fail("DAQ device " + device + " is in use by another process (it holds the device's lock)");
      }
      fail("cannot lock DAQ device " + device + ": " + std::strerror(e));
    }
  }

  unsigned find_subdevice(int type, const char* what) const {
    const int s = comedi_find_subdevice_by_type(dev, type, 0);
    if (s < 0) {
      fail("DAQ device " + path + " (" + driver() + " " + board() + ") has no " + what +
           " subdevice");
    }
    return static_cast<unsigned>(s);
  }

  void configure_channel(std::size_t i, const AnalogChannel& cfg, bool output) {
    Channel& c = ch[i];
    c.key = kKeys[i];
    c.output = output;
    c.subdevice = output ? ao : ai;
    const char* what = output ? "analog output" : "analog input";
    const int n = comedi_get_n_channels(dev, c.subdevice);
    if (cfg.channel < 0 || cfg.channel >= n) {
      fail(std::string(c.key) + ".channel = " + std::to_string(cfg.channel) + ": board " + board() +
           " on " + path + " has no such channel (" + what + " subdevice " +
           std::to_string(c.subdevice) + " has " + std::to_string(n) + " channels, 0.." +
           std::to_string(n - 1) + ")");
    }
    c.channel = static_cast<unsigned>(cfg.channel);
    const std::string wanted = "[" + num(cfg.min_v) + ", " + num(cfg.max_v) + "] V";
    const int r = comedi_find_range(dev, c.subdevice, c.channel, UNIT_volt, cfg.min_v, cfg.max_v);
    const comedi_range* range =
        r >= 0 ? comedi_get_range(dev, c.subdevice, c.channel, static_cast<unsigned>(r)) : nullptr;
    if (range == nullptr || std::abs(range->min - cfg.min_v) > kRangeMatchToleranceV ||
        std::abs(range->max - cfg.max_v) > kRangeMatchToleranceV) {
      fail(std::string(c.key) + ": range " + wanted + " (min_v, max_v) is not a range of " +
           board() + " " + what + " subdevice " + std::to_string(c.subdevice) + " channel " +
           std::to_string(c.channel) + "; available: " + ranges_text(dev, c.subdevice, c.channel));
    }
    c.range = static_cast<unsigned>(r);
    c.min_v = range->min;
    c.max_v = range->max;
    c.maxdata = comedi_get_maxdata(dev, c.subdevice, c.channel);
    if (c.maxdata == 0) {
      fail(std::string(c.key) + ": " + what + " subdevice " + std::to_string(c.subdevice) + " of " +
           board() + " reports maxdata 0");
    }
  }

  void refuse_shared_channel(std::size_t a, std::size_t b) const {
    if (ch[a].channel != ch[b].channel) return;
    fail(std::string(ch[b].key) + ".channel = " + std::to_string(ch[b].channel) +
         " is the same channel as " + ch[a].key + ".channel");
  }

  void lock(unsigned subdevice, const char* what, bool& locked) {
    if (comedi_lock(dev, subdevice) != 0) {
      const int e = comedi_errno();
      if (e == EBUSY) {
        fail(std::string(what) + " subdevice " + std::to_string(subdevice) + " of " + path +
             " is locked by another process");
      }
      fail("cannot lock " + std::string(what) + " subdevice " + std::to_string(subdevice) + " of " +
           path + ": " + comedi_strerror(e));
    }
    locked = true;
  }

  // Softcal where the file provides it, hardcal everywhere else (see the class comment).
  void load_calibration(const std::string& configured) {
    const bool soft_ai = (comedi_get_subdevice_flags(dev, ai) & SDF_SOFT_CALIBRATED) != 0;
    const bool soft_ao = (comedi_get_subdevice_flags(dev, ao) & SDF_SOFT_CALIBRATED) != 0;
    CalibrationFile file;
    if (!soft_ai && !soft_ao) {
      calibration_note = "the board is calibrated in hardware (no SDF_SOFT_CALIBRATED subdevice)";
      if (!configured.empty()) {
        calibration_note += "; daq.calibration_file " + configured + " is not used";
      }
    } else {
      std::string p = configured;
      if (p.empty()) {
        char* def = comedi_get_default_calibration_path(dev);
        if (def != nullptr) {
          p = def;
          std::free(def);
        }
      }
      // Checked before parsing: libcomedi 0.11 leaks its result when the file cannot be opened,
      // and errno names the reason better than a NULL does.
      const int readable = p.empty() ? ENOENT : (::access(p.c_str(), R_OK) == 0 ? 0 : errno);
      const std::string what =
          configured.empty() ? "calibration file " + p : "daq.calibration_file = " + configured;
      if (readable != 0 && !configured.empty()) {
        fail(what + ": cannot read it: " + std::strerror(readable));
      }
      if (readable == 0) {
        file.cal = comedi_parse_calibration_file(p.c_str());
        if (file.cal == nullptr) {
          fail(what + ": not a Comedi calibration file (libcomedi cannot parse it)");
        }
      }
      if (file.cal == nullptr) {
        calibration_note = "no calibration file at the default path " +
                           (p.empty() ? std::string("(unknown)") : p) + " (" +
                           std::strerror(readable) +
                           "; run comedi_soft_calibrate, or set daq.calibration_file)";
      } else {
        const char* fd = file.cal->driver_name != nullptr ? file.cal->driver_name : "";
        const char* fb = file.cal->board_name != nullptr ? file.cal->board_name : "";
        if (driver() != fd || board() != fb) {
          fail(what + " is for driver " + fd + " board " + fb + ", not " + driver() + " " +
               board() + " on " + path);
        }
        calibration_file = p;
      }
    }
    bool any_soft = false;
    for (Channel& c : ch) {
      const bool soft = c.output ? soft_ao : soft_ai;
      if (soft && file.cal != nullptr && softcal(c, *file.cal)) {
        c.source = CalibrationSource::kSoftcal;
        any_soft = true;
      } else {
        hardcal(c);
      }
    }
    if (!any_soft && !calibration_file.empty()) {
      calibration_note = calibration_file + " has no polynomial for the channels in use";
      calibration_file.clear();
    }
  }

  bool softcal(Channel& c, const comedi_calibration_t& cal) const {
    comedi_polynomial_t to{};
    comedi_polynomial_t from{};
    if (comedi_get_softcal_converter(c.subdevice, c.channel, c.range, COMEDI_TO_PHYSICAL, &cal,
                                     &to) != 0) {
      return false;
    }
    // Outputs need both directions: FROM to write, TO to report what the DAC produced. Order-1
    // polynomials get the missing one from libcomedi's parser; higher orders may lack it.
    if (c.output && comedi_get_softcal_converter(c.subdevice, c.channel, c.range,
                                                 COMEDI_FROM_PHYSICAL, &cal, &from) != 0) {
      return false;
    }
    if (!valid_polynomial(to) || (c.output && !valid_polynomial(from))) {
      fail("calibration file " + calibration_file + ": the polynomial for " + c.key +
           " (subdevice " + std::to_string(c.subdevice) + ", channel " + std::to_string(c.channel) +
           ", range " + std::to_string(c.range) +
           ") has an order above 3 or non-finite coefficients");
    }
    c.to_phys = to;
    c.from_phys = from;
    return true;
  }

  void hardcal(Channel& c) const {
    c.source = CalibrationSource::kHardcal;
    if (comedi_get_hardcal_converter(dev, c.subdevice, c.channel, c.range, COMEDI_TO_PHYSICAL,
                                     &c.to_phys) != 0 ||
        (c.output && comedi_get_hardcal_converter(dev, c.subdevice, c.channel, c.range,
                                                  COMEDI_FROM_PHYSICAL, &c.from_phys) != 0)) {
      fail(std::string(c.key) + ": no hardcal converter for subdevice " +
           std::to_string(c.subdevice) + " channel " + std::to_string(c.channel) + ": " +
           comedi_error());
    }
  }

  void build_instructions() {
    for (std::size_t i = 0; i < ch.size(); ++i) {
      comedi_insn& insn = insns[i];
      insn.insn = ch[i].output ? INSN_WRITE : INSN_READ;
      insn.n = 1;
      insn.data = &data[i];
      insn.subdev = ch[i].subdevice;
      insn.chanspec = CR_PACK(ch[i].channel, ch[i].range, AREF_GROUND);
    }
    read_list.n_insns = 2;
    read_list.insns = &insns[kTheta];
    write_list.n_insns = 2;
    write_list.insns = &insns[kMotor];
  }

  // Volts -> code, clamped to the range and then to [0, maxdata]; `clamped` if either bit.
  lsampl_t to_code(const Channel& c, double volts, bool& clamped) const noexcept {
    if (!std::isfinite(volts)) volts = 0.0;  // the Daq wrapper never passes these
    const double v = std::clamp(volts, c.min_v, c.max_v);
    clamped = clamped || v != volts;
    const double x = std::nearbyint(evaluate(c.from_phys, v));
    const double top = static_cast<double>(c.maxdata);
    if (!(x >= 0.0)) {
      clamped = true;
      return 0;
    }
    if (x > top) {
      clamped = true;
      return c.maxdata;
    }
    return static_cast<lsampl_t>(x);
  }

  IoStatus read(DaqInputs& in) noexcept {
    if (comedi_do_insnlist(dev, &read_list) != static_cast<int>(read_list.n_insns)) {
      last_errno = comedi_errno();
      return IoStatus::kReadError;
    }
    last_read = {data[kTheta], data[kStrain]};
    in.v_theta_v = comedi_to_physical(data[kTheta], &ch[kTheta].to_phys);
    in.v_vib_v = comedi_to_physical(data[kStrain], &ch[kStrain].to_phys);
    in.theta_saturated = data[kTheta] == 0 || data[kTheta] >= ch[kTheta].maxdata;
    in.vib_saturated = data[kStrain] == 0 || data[kStrain] >= ch[kStrain].maxdata;
    return IoStatus::kOk;
  }

  IoStatus write(double motor_v, double pzt_v, double& motor_applied,
                 double& pzt_applied) noexcept {
    bool clamped = false;
    data[kMotor] = to_code(ch[kMotor], motor_v, clamped);
    data[kPzt] = to_code(ch[kPzt], pzt_v, clamped);
    if (comedi_do_insnlist(dev, &write_list) != static_cast<int>(write_list.n_insns)) {
      last_errno = comedi_errno();
      motor_applied = std::nan("");
      pzt_applied = std::nan("");
      return IoStatus::kWriteError;
    }
    motor_applied = comedi_to_physical(data[kMotor], &ch[kMotor].to_phys);
    pzt_applied = comedi_to_physical(data[kPzt], &ch[kPzt].to_phys);
    return clamped ? IoStatus::kSaturated : IoStatus::kOk;
  }
};

ComediDaq::ComediDaq(const DaqParams& daq, const AmplifiersParams& amplifiers)
    : Daq(amplifiers), impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.open(daq.device);
  m.ai = m.find_subdevice(COMEDI_SUBD_AI, "analog input");
  m.ao = m.find_subdevice(COMEDI_SUBD_AO, "analog output");
  m.configure_channel(kTheta, daq.theta_in, false);
  m.configure_channel(kStrain, daq.strain_in, false);
  m.configure_channel(kMotor, daq.motor_out, true);
  m.configure_channel(kPzt, daq.pzt_out, true);
  m.refuse_shared_channel(kTheta, kStrain);
  m.refuse_shared_channel(kMotor, kPzt);
  m.lock(m.ai, "analog input", m.ai_locked);
  m.lock(m.ao, "analog output", m.ao_locked);
  m.load_calibration(daq.calibration_file);
  m.build_instructions();
  double vm = 0.0;
  double vp = 0.0;
  if (m.write(0.0, 0.0, vm, vp) == IoStatus::kWriteError) {
    throw std::runtime_error("cannot write 0 V to the outputs of " + m.path + ": " +
                             comedi_strerror(m.last_errno));
  }
}

ComediDaq::~ComediDaq() {
  // Every exit leaves the amplifiers at 0 V; Impl then unlocks and closes.
  double vm = 0.0;
  double vp = 0.0;
  impl_->write(0.0, 0.0, vm, vp);
}

std::string ComediDaq::describe() const {
  const Impl& m = *impl_;
  std::ostringstream os;
  const int version = comedi_get_version_code(m.dev);
  const int n_subdevices = comedi_get_n_subdevices(m.dev);
  os << "device:      " << m.path << "\n"
     << "driver:      " << m.driver() << "\n"
     << "board:       " << m.board() << "\n"
     << "comedi:      " << ((version >> 16) & 0xff) << "." << ((version >> 8) & 0xff) << "."
     << (version & 0xff) << "\n"
     << "subdevices:  " << n_subdevices << "\n";
  for (int i = 0; i < n_subdevices; ++i) {
    const auto s = static_cast<unsigned>(i);
    const int type = comedi_get_subdevice_type(m.dev, s);
    os << std::right << std::setw(4) << i << "  ";
    if (type == COMEDI_SUBD_UNUSED) {
      os << "unused\n";
      continue;
    }
    os << std::left << std::setw(9) << subdevice_type_name(type);
    os << "channels " << std::setw(6) << comedi_get_n_channels(m.dev, s) << "maxdata "
       << std::setw(12) << comedi_get_maxdata(m.dev, s, 0);
    if (comedi_maxdata_is_chan_specific(m.dev, s) == 1) os << "(channel 0; per channel)  ";
    os << "ranges " << ranges_text(m.dev, s, 0);
    if (comedi_range_is_chan_specific(m.dev, s) == 1) os << " (channel 0; per channel)";
    const int flags = comedi_get_subdevice_flags(m.dev, s);
    if (flags >= 0 && (flags & SDF_SOFT_CALIBRATED) != 0) os << "  soft-calibrated";
    if (s == m.ai || s == m.ao) os << "  [in use, locked]";
    os << "\n";
  }
  os << "channels in use:\n";
  for (const Impl::Channel& c : m.ch) {
    os << "  " << std::setw(15) << c.key << (c.output ? "ao" : "ai") << " subdevice " << c.subdevice
       << " channel " << c.channel << "  range " << c.range << " [" << num(c.min_v) << ", "
       << num(c.max_v) << "] V  maxdata " << c.maxdata << "  " << to_string(c.source) << "\n";
  }
  os << "calibration: ";
  if (!m.calibration_file.empty()) {
    os << m.calibration_file << " (softcal)\n";
  } else {
    os << "hardcal: " << m.calibration_note << "\n";
  }
  return os.str();
}

CalibrationSource ComediDaq::calibration_source(DaqChannel channel) const noexcept {
  return impl_->ch[static_cast<std::size_t>(channel)].source;
}

const std::string& ComediDaq::calibration_file() const noexcept { return impl_->calibration_file; }

unsigned ComediDaq::ai_subdevice() const noexcept { return impl_->ai; }
unsigned ComediDaq::ao_subdevice() const noexcept { return impl_->ao; }

ComediCodes ComediDaq::last_codes() const noexcept {
  const Impl& m = *impl_;
  return ComediCodes{m.last_read[0], m.last_read[1], m.data[kMotor], m.data[kPzt]};
}

int ComediDaq::last_errno() const noexcept { return impl_->last_errno; }

IoStatus ComediDaq::do_read(DaqInputs& in) noexcept { return impl_->read(in); }

IoStatus ComediDaq::do_write(double motor_daq_v, double pzt_daq_v, double& motor_applied_daq_v,
                             double& pzt_applied_daq_v) noexcept {
  return impl_->write(motor_daq_v, pzt_daq_v, motor_applied_daq_v, pzt_applied_daq_v);
}

}  // namespace flexctl::hal
