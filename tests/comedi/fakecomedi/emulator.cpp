// The kernel side of the Comedi ioctl ABI for the fake boards, with the errno rules of
// drivers/comedi/comedi_fops.c (see docs/comedi-fake.md, 'The kernel ABI it implements').
// Written from the uapi header; every function runs under the fake's mutex, like the kernel's
// dev->mutex.

#include <errno.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "fake_device.hpp"

namespace fakecomedi {

namespace {

constexpr unsigned kVersionCode = 0x00074c;  // what the mainline kernel reports (0.7.76)
constexpr unsigned kMaxSamples = 65536;      // the kernel's MAX_SAMPLES per instruction
constexpr unsigned kTimerType = 5;           // SUBDINFO.timer_type is always 5
constexpr unsigned kWaitLimitNs = 100000;    // INSN_WAIT refuses data[0] >= 100 us
constexpr unsigned kMidScale = 0x8000;       // AO reset code of the 16-bit boards (0 V nominal)

constexpr int uv(double volts) { return static_cast<int>(volts * 1e6); }

// Ranges in the kernel's micro-units; range_unknown is what the core gives range-less subdevices.
constexpr comedi_krange kBipolar10_5[] = {{uv(-10), uv(10), UNIT_volt}, {uv(-5), uv(5), UNIT_volt}};
constexpr comedi_krange kNiM622xAi[] = {{uv(-10), uv(10), UNIT_volt},
                                        {uv(-5), uv(5), UNIT_volt},
                                        {uv(-1), uv(1), UNIT_volt},
                                        {uv(-0.2), uv(0.2), UNIT_volt}};
constexpr comedi_krange kBipolar10[] = {{uv(-10), uv(10), UNIT_volt}};
constexpr comedi_krange kDigital[] = {{0, uv(1), UNIT_volt}};
constexpr comedi_krange kUnknown[] = {{0, uv(1), UNIT_none}};

template <unsigned N>
constexpr SubdeviceSpec subdevice(Role role, unsigned type, unsigned n_chan, unsigned flags,
                                  lsampl_t maxdata, unsigned len_chanlist,
                                  const comedi_krange (&ranges)[N], bool writable = false) {
  return SubdeviceSpec{role, type, n_chan, flags, maxdata, len_chanlist, ranges, N, writable};
}

constexpr SubdeviceSpec kUnusedSubdevice{};

constexpr BoardProfile kBoards[] = {
    {
        .key = "comedi_test",
        .driver = "comedi_test",
        .board = "comedi_test",
        .n_subdevices = 2,
        .subdevices = {subdevice(Role::kAi, COMEDI_SUBD_AI, 8, SDF_READABLE | SDF_GROUND, 0xffff, 8,
                                 kBipolar10_5),
                       subdevice(Role::kAo, COMEDI_SUBD_AO, 8, SDF_WRITABLE | SDF_GROUND, 0xffff, 8,
                                 kBipolar10_5)},
        .ai = 0,
        .ao = 1,
        .code_loopback = true,
        .default_wiring = Wiring::kLoopback,
        .ai_error = {},
        .ao_error = {},
    },
    {
        .key = "ni-6221",
        .driver = "ni_pcimio",
        .board = "pci-6221",
        .n_subdevices = 14,
        .subdevices =
            {
                subdevice(Role::kAi, COMEDI_SUBD_AI, 16,
                          SDF_READABLE | SDF_DIFF | SDF_DITHER | SDF_GROUND | SDF_COMMON |
                              SDF_OTHER | SDF_SOFT_CALIBRATED,
                          0xffff, 512, kNiM622xAi),
                subdevice(Role::kAo, COMEDI_SUBD_AO, 2,
                          SDF_WRITABLE | SDF_DEGLITCH | SDF_GROUND | SDF_SOFT_CALIBRATED, 0xffff, 2,
                          kBipolar10),
                subdevice(Role::kDio, COMEDI_SUBD_DIO, 8, SDF_READABLE | SDF_WRITABLE, 1, 8,
                          kDigital),
                kUnusedSubdevice,  // 8255
                kUnusedSubdevice,
                subdevice(Role::kConfigOnly, COMEDI_SUBD_CALIB, 1, SDF_INTERNAL, 0, 1, kUnknown),
                subdevice(Role::kRegister, COMEDI_SUBD_MEMORY, 1024, SDF_READABLE | SDF_INTERNAL,
                          0xff, 1, kUnknown),
                subdevice(Role::kDio, COMEDI_SUBD_DIO, 16,
                          SDF_READABLE | SDF_WRITABLE | SDF_INTERNAL, 1, 16, kDigital),  // PFI
                kUnusedSubdevice,                                                        // cs5529
                subdevice(Role::kConfigOnly, COMEDI_SUBD_SERIAL, 1,
                          SDF_READABLE | SDF_WRITABLE | SDF_INTERNAL, 0xff, 1, kUnknown),
                subdevice(Role::kDio, COMEDI_SUBD_DIO, 8,
                          SDF_READABLE | SDF_WRITABLE | SDF_INTERNAL, 1, 8, kDigital),  // RTSI
                subdevice(Role::kRegister, COMEDI_SUBD_COUNTER, 3,
                          SDF_READABLE | SDF_WRITABLE | SDF_LSAMPL, 0xffffffff, 1, kUnknown, true),
                subdevice(Role::kRegister, COMEDI_SUBD_COUNTER, 3,
                          SDF_READABLE | SDF_WRITABLE | SDF_LSAMPL, 0xffffffff, 1, kUnknown, true),
                subdevice(Role::kRegister, COMEDI_SUBD_COUNTER, 1, SDF_READABLE | SDF_WRITABLE, 0xf,
                          1, kUnknown, true),  // frequency output
            },
        .ai = 0,
        .ao = 1,
        .code_loopback = false,
        .default_wiring = Wiring::kBeam,
        // The deliberate analog error the calibration fixture corrects (keep in step with
        // tests/comedi/fixtures/make_ni_6221_calibration.py). AI per range, AO per channel.
        .ai_error =
            {{+2.5e-3, +6.0e-3}, {+2.0e-3, +3.5e-3}, {-1.5e-3, -6.0e-4}, {+3.0e-3, +1.5e-4}},
        .ao_error = {{-2.0e-3, +4.0e-3}, {+1.5e-3, -3.0e-3}},
    },
};

const SubdeviceSpec& spec(const Device& d, unsigned s) noexcept { return d.board->subdevices[s]; }

double range_min(const comedi_krange& r) noexcept { return r.min * 1e-6; }
double range_max(const comedi_krange& r) noexcept { return r.max * 1e-6; }

// Pin voltage seen by AI `ch` [V].
double ai_pin_volts(const Device& d, unsigned ch) noexcept {
  if (ch < kMaxAiChannels && d.pinned[ch]) return d.pinned_v[ch];
  switch (d.wiring) {
    case Wiring::kBeam:
      return d.beam != nullptr ? beam_sensor_volts(*d.beam, ch) : 0.0;
    case Wiring::kLoopback:
      return ch < spec(d, d.board->ao).n_chan ? ao_pin_volts(d, ch) : 0.0;
    case Wiring::kNone:
      break;
  }
  return 0.0;
}

// One conversion: the board's gain/offset error, then an ideal ADC rounding to the nearest code
// (so the nominal comedi_to_phys of the code is within half an LSB) and saturating at the rails.
lsampl_t ai_code(const Device& d, unsigned ch, unsigned range) noexcept {
  const SubdeviceSpec& ai = spec(d, d.board->ai);
  const bool pinned = ch < kMaxAiChannels && d.pinned[ch];
  if (d.wiring == Wiring::kLoopback && d.board->code_loopback && !pinned) {
    return ch < spec(d, d.board->ao).n_chan ? d.values[d.board->ao][ch] : ai.maxdata / 2;
  }
  const AnalogError& e = d.board->ai_error[range < kMaxAiRanges ? range : 0];
  const double v = (1.0 + e.gain) * ai_pin_volts(d, ch) + e.offset_v;
  const double lo = range_min(ai.ranges[range]);
  const double hi = range_max(ai.ranges[range]);
  const double x = std::nearbyint((v - lo) / (hi - lo) * ai.maxdata);
  if (!(x > 0.0)) return 0;  // NaN reads as the low rail
  if (x >= ai.maxdata) return ai.maxdata;
  return static_cast<lsampl_t>(x);
}

void trace(const Device& d, const char* what, unsigned a, unsigned b, long ret) noexcept {
  if (!d.trace) return;
  std::fprintf(stderr, "fakecomedi: %s %s %u %u -> %ld\n", d.path, what, a, b, ret);
}

void sleep_ns(long ns) noexcept {
  if (ns <= 0) return;
  timespec t{static_cast<time_t>(ns / 1000000000L), ns % 1000000000L};
  while (clock_nanosleep(CLOCK_MONOTONIC, 0, &t, &t) == EINTR) {
  }
}

double seconds_between(const timespec& a, const timespec& b) noexcept {
  return static_cast<double>(b.tv_sec - a.tv_sec) +
         static_cast<double>(b.tv_nsec - a.tv_nsec) * 1e-9;
}

// Plant time before the instructions of one INSN/INSNLIST ioctl run (see fakecomedi.h).
void advance_plant(Device& d, bool touches_analog, bool reads_ai) noexcept {
  if (d.wiring != Wiring::kBeam || d.beam == nullptr) return;
  const double ao0 = ao_pin_volts(d, 0);
  const double ao1 = ao_pin_volts(d, 1);
  if (d.step_ms > 0.0) {
    if (!reads_ai) return;
    if (!d.clock_started) {
      d.clock_started = true;
      return;
    }
    d.counters.plant_substeps += advance_beam(*d.beam, d.step_ms * 1e-3, ao0, ao1);
    return;
  }
  if (!touches_analog) return;
  timespec now{};
  clock_gettime(CLOCK_MONOTONIC, &now);
  if (!d.clock_started) {
    d.clock_started = true;
    d.last_advance = now;
    return;
  }
  const double dt = seconds_between(d.last_advance, now);
  d.last_advance = now;
  d.counters.plant_substeps += advance_beam(*d.beam, dt, ao0, ao1);
}

bool is_ai_read(const Device& d, const comedi_insn& insn) noexcept {
  return insn.insn == INSN_READ && insn.subdev == d.board->ai;
}
bool is_ao_write(const Device& d, const comedi_insn& insn) noexcept {
  return insn.insn == INSN_WRITE && insn.subdev == d.board->ao;
}

// Decides, once per ioctl, whether this ioctl's first matching instruction fails.
bool injection_fires(Injection& inj) noexcept {
  if (inj.count == 0 || inj.failed >= inj.count) return false;
  ++inj.seen;
  if (inj.seen <= inj.after) return false;
  ++inj.failed;
  return true;
}

long do_dio_config(Device& d, unsigned s, const comedi_insn& insn) noexcept {
  if (insn.n < 1) return -EINVAL;
  const unsigned bit = 1U << CR_CHAN(insn.chanspec);
  switch (insn.data[0]) {
    case INSN_CONFIG_DIO_INPUT:
      d.dio_output[s] &= ~bit;
      return insn.n;
    case INSN_CONFIG_DIO_OUTPUT:
      d.dio_output[s] |= bit;
      return insn.n;
    case INSN_CONFIG_DIO_QUERY:
      if (insn.n < 2) return -EINVAL;
      insn.data[1] = (d.dio_output[s] & bit) != 0 ? COMEDI_OUTPUT : COMEDI_INPUT;
      return insn.n;
    default:
      return -EINVAL;
  }
}

// DIO lines are packed in values[s][0]; output lines hold what was written, inputs read 0.
long do_dio_bits(Device& d, unsigned s, const comedi_insn& insn) noexcept {
  if (insn.n != 2) return -EINVAL;
  const SubdeviceSpec& sp = spec(d, s);
  // The core shifts by the base channel for subdevices of up to 32 lines.
  const unsigned shift = sp.n_chan <= 32 ? CR_CHAN(insn.chanspec) : 0;
  const std::uint32_t all = sp.n_chan >= 32 ? 0xffffffffU : (1U << sp.n_chan) - 1U;
  const std::uint32_t mask = (insn.data[0] << shift) & d.dio_output[s] & all;
  std::uint32_t& state = d.values[s][0];
  state = (state & ~mask) | ((insn.data[1] << shift) & mask);
  insn.data[1] = (state & d.dio_output[s]) >> shift;
  return 2;
}

long do_read(Device& d, unsigned s, const comedi_insn& insn) noexcept {
  const SubdeviceSpec& sp = spec(d, s);
  const unsigned ch = CR_CHAN(insn.chanspec);
  lsampl_t value = 0;
  switch (sp.role) {
    case Role::kAi:
      value = ai_code(d, ch, CR_RANGE(insn.chanspec));
      d.counters.ai_reads += 1;
      break;
    case Role::kAo:
    case Role::kRegister:
      value = d.values[s][ch];
      break;
    case Role::kDio:
      value = (d.values[s][0] & d.dio_output[s]) >> ch & 1U;
      break;
    case Role::kConfigOnly:
    case Role::kUnused:
      return -EINVAL;
  }
  for (unsigned i = 0; i < insn.n; ++i) insn.data[i] = value;
  return insn.n;
}

long do_write(Device& d, unsigned s, const comedi_insn& insn) noexcept {
  const SubdeviceSpec& sp = spec(d, s);
  const unsigned ch = CR_CHAN(insn.chanspec);
  if (insn.n == 0) return 0;
  const lsampl_t last = insn.data[insn.n - 1];
  switch (sp.role) {
    case Role::kAo:
      d.values[s][ch] = last;
      d.ao_range[ch] = CR_RANGE(insn.chanspec);
      d.counters.ao_writes += 1;
      return insn.n;
    case Role::kRegister:
      if (!sp.writable) return -EINVAL;
      d.values[s][ch] = last;
      return insn.n;
    case Role::kDio: {
      const unsigned bit = 1U << ch;
      if ((d.dio_output[s] & bit) != 0) {
        d.values[s][0] = last != 0 ? (d.values[s][0] | bit) : (d.values[s][0] & ~bit);
      }
      return insn.n;
    }
    case Role::kAi:
    case Role::kConfigOnly:
    case Role::kUnused:
      break;
  }
  return -EINVAL;
}

// One instruction, as the kernel's parse_insn(). `fail_errno` > 0 makes the driver part fail.
long run_insn(Device& d, int file_id, comedi_insn& insn, int fail_errno) noexcept {
  if (insn.n > 0 && insn.data == nullptr) return -EFAULT;
  if ((insn.insn & INSN_MASK_SPECIAL) != 0) {
    switch (insn.insn) {
      case INSN_GTOD: {
        if (insn.n != 2) return -EINVAL;
        timespec now{};
        clock_gettime(CLOCK_REALTIME, &now);
        insn.data[0] = static_cast<lsampl_t>(now.tv_sec);
        insn.data[1] = static_cast<lsampl_t>(now.tv_nsec / 1000);
        return 2;
      }
      case INSN_WAIT:
        if (insn.n != 1 || insn.data[0] >= kWaitLimitNs) return -EINVAL;
        sleep_ns(static_cast<long>(insn.data[0]));
        return 1;
      case INSN_INTTRIG:
        if (insn.n != 1 || insn.subdev >= d.board->n_subdevices) return -EINVAL;
        return -EINVAL;  // no subdevice has an asynchronous command to trigger
      default:
        return -EINVAL;
    }
  }
  if (insn.subdev >= d.board->n_subdevices) return -EINVAL;
  const unsigned s = insn.subdev;
  const SubdeviceSpec& sp = spec(d, s);
  if (sp.role == Role::kUnused) return -EIO;
  if (d.lock_owner[s] != 0 && d.lock_owner[s] != file_id) return -EACCES;
  if (CR_CHAN(insn.chanspec) >= sp.n_chan || CR_RANGE(insn.chanspec) >= sp.n_ranges) {
    return -EINVAL;
  }
  long ret = -EINVAL;
  switch (insn.insn) {
    case INSN_READ:
      ret = fail_errno > 0 ? -fail_errno : do_read(d, s, insn);
      break;
    case INSN_WRITE:
      for (unsigned i = 0; i < insn.n; ++i) {
        if (insn.data[i] > sp.maxdata) return -EINVAL;  // checked by the core, before the driver
      }
      ret = fail_errno > 0 ? -fail_errno : do_write(d, s, insn);
      break;
    case INSN_BITS:
      ret = sp.role == Role::kDio ? do_dio_bits(d, s, insn) : -EINVAL;
      break;
    case INSN_CONFIG:
      ret = sp.role == Role::kDio ? do_dio_config(d, s, insn) : -EINVAL;
      break;
    default:
      break;
  }
  if (fail_errno > 0) d.counters.injected_errors += 1;
  sleep_ns(d.latency_ns);
  return ret;
}

// COMEDI_INSN and COMEDI_INSNLIST share this: the plant and the injection see one ioctl.
long run_insns(Device& d, int file_id, comedi_insn* insns, unsigned n_insns) noexcept {
  bool reads_ai = false;
  bool writes_ao = false;
  bool touches_analog = false;
  for (unsigned i = 0; i < n_insns; ++i) {
    reads_ai = reads_ai || is_ai_read(d, insns[i]);
    writes_ao = writes_ao || is_ao_write(d, insns[i]);
    const bool special = (insns[i].insn & INSN_MASK_SPECIAL) != 0;  // GTOD, WAIT: no subdevice
    touches_analog =
        touches_analog ||
        (!special && (insns[i].subdev == d.board->ai || insns[i].subdev == d.board->ao));
  }
  advance_plant(d, touches_analog, reads_ai);
  bool fail_read = reads_ai && injection_fires(d.inject[FAKECOMEDI_READ]);
  bool fail_write = writes_ao && injection_fires(d.inject[FAKECOMEDI_WRITE]);
  for (unsigned i = 0; i < n_insns; ++i) {
    int fail = 0;
    if (fail_read && is_ai_read(d, insns[i])) {
      fail = d.inject[FAKECOMEDI_READ].err;
      fail_read = false;
    } else if (fail_write && is_ao_write(d, insns[i])) {
      fail = d.inject[FAKECOMEDI_WRITE].err;
      fail_write = false;
    }
    const long r = run_insn(d, file_id, insns[i], fail);
    if (r < 0) return r;
  }
  return n_insns;
}

long do_devinfo(const Device& d, comedi_devinfo* info) noexcept {
  if (info == nullptr) return -EFAULT;
  std::memset(info, 0, sizeof(*info));
  info->version_code = kVersionCode;
  info->n_subdevs = d.board->n_subdevices;
  std::snprintf(info->driver_name, sizeof(info->driver_name), "%s", d.board->driver);
  std::snprintf(info->board_name, sizeof(info->board_name), "%s", d.board->board);
  info->read_subdevice = -1;  // no subdevice supports commands
  info->write_subdevice = -1;
  return 0;
}

long do_subdinfo(const Device& d, int file_id, comedi_subdinfo* out) noexcept {
  if (out == nullptr) return -EFAULT;
  for (unsigned i = 0; i < d.board->n_subdevices; ++i) {
    const SubdeviceSpec& sp = spec(d, i);
    comedi_subdinfo& u = out[i];
    std::memset(&u, 0, sizeof(u));
    u.type = sp.type;
    u.n_chan = sp.n_chan;
    u.subd_flags = sp.flags;
    if (d.lock_owner[i] != 0) u.subd_flags |= SDF_LOCKED;
    if (d.lock_owner[i] == file_id) u.subd_flags |= SDF_LOCK_OWNER;
    u.timer_type = kTimerType;
    u.len_chanlist = sp.len_chanlist;
    u.maxdata = sp.maxdata;
    u.range_type = sp.role == Role::kUnused ? 0 : (i << 24) | sp.n_ranges;
    u.insn_bits_support = sp.role == Role::kDio ? COMEDI_SUPPORTED : COMEDI_UNSUPPORTED;
  }
  return 0;
}

long do_chaninfo(const Device& d, const comedi_chaninfo* ci) noexcept {
  if (ci == nullptr) return -EFAULT;
  if (ci->subdev >= d.board->n_subdevices) return -EINVAL;
  // No board here has per-channel maxdata or range lists, and the kernel never serves flaglist.
  if (ci->maxdata_list != nullptr || ci->flaglist != nullptr || ci->rangelist != nullptr) {
    return -EINVAL;
  }
  return 0;
}

long do_rangeinfo(const Device& d, const comedi_rangeinfo* ri) noexcept {
  if (ri == nullptr) return -EFAULT;
  const unsigned s = (ri->range_type >> 24) & 0xf;
  if (s >= d.board->n_subdevices) return -EINVAL;
  const SubdeviceSpec& sp = spec(d, s);
  if (sp.role == Role::kUnused || RANGE_LENGTH(ri->range_type) != sp.n_ranges) return -EINVAL;
  if (ri->range_ptr == nullptr) return -EFAULT;
  std::memcpy(ri->range_ptr, sp.ranges, sizeof(comedi_krange) * sp.n_ranges);
  return 0;
}

long do_lock(Device& d, int file_id, unsigned long s) noexcept {
  if (s >= d.board->n_subdevices) return -EINVAL;
  if (d.lock_owner[s] != 0) return -EBUSY;  // the kernel refuses a second lock, even its own
  d.lock_owner[s] = file_id;
  return 0;
}

long do_unlock(Device& d, int file_id, unsigned long s) noexcept {
  if (s >= d.board->n_subdevices) return -EINVAL;
  if (d.lock_owner[s] != 0 && d.lock_owner[s] != file_id) return -EACCES;
  d.lock_owner[s] = 0;
  return 0;
}

long do_poll(const Device& d, int file_id, unsigned long s) noexcept {
  if (s >= d.board->n_subdevices) return -EINVAL;
  if (d.lock_owner[s] != 0 && d.lock_owner[s] != file_id) return -EACCES;
  return 0;  // never busy: nothing to poll
}

}  // namespace

const BoardProfile* find_board(const char* key) noexcept {
  if (key == nullptr) return nullptr;
  for (const BoardProfile& b : kBoards) {
    if (std::strcmp(b.key, key) == 0) return &b;
  }
  return nullptr;
}

void reset_device(Device& d, const BoardProfile& board, Wiring wiring) noexcept {
  d.board = &board;
  d.wiring = wiring;
  std::memset(d.values, 0, sizeof(d.values));
  std::memset(d.dio_output, 0, sizeof(d.dio_output));
  std::memset(d.lock_owner, 0, sizeof(d.lock_owner));
  std::memset(d.ao_range, 0, sizeof(d.ao_range));
  std::memset(d.pinned, 0, sizeof(d.pinned));
  std::memset(d.pinned_v, 0, sizeof(d.pinned_v));
  for (unsigned ch = 0; ch < board.subdevices[board.ao].n_chan; ++ch) {
    d.values[board.ao][ch] = kMidScale;
  }
  d.inject[0] = Injection{};
  d.inject[1] = Injection{};
  d.latency_ns = 0;
  d.step_ms = 0.0;
  d.clock_started = false;
  d.counters = fakecomedi_counters{};
  // The plant itself is built by the first open() (interpose.cpp), not here: this also runs
  // when the state is created, possibly from an access() long before anyone opens the node.
  if (d.beam != nullptr) reset_beam(*d.beam);
}

double ao_pin_volts(const Device& d, unsigned ch) noexcept {
  const SubdeviceSpec& ao = spec(d, d.board->ao);
  if (ch >= ao.n_chan || ch >= kMaxAoChannels) return 0.0;
  const comedi_krange& r = ao.ranges[d.ao_range[ch]];
  const double lo = range_min(r);
  const double nominal = lo + d.values[d.board->ao][ch] * (range_max(r) - lo) / ao.maxdata;
  const AnalogError& e = d.board->ao_error[ch];
  return (1.0 + e.gain) * nominal + e.offset_v;
}

long device_ioctl(Device& d, int file_id, unsigned request, unsigned long arg) noexcept {
  void* const p = reinterpret_cast<void*>(arg);
  long ret = -ENOTTY;
  switch (request) {
    case COMEDI_DEVINFO:
      ret = do_devinfo(d, static_cast<comedi_devinfo*>(p));
      break;
    case COMEDI_SUBDINFO:
      ret = do_subdinfo(d, file_id, static_cast<comedi_subdinfo*>(p));
      break;
    case COMEDI_CHANINFO:
      ret = do_chaninfo(d, static_cast<const comedi_chaninfo*>(p));
      break;
    case COMEDI_RANGEINFO:
      ret = do_rangeinfo(d, static_cast<const comedi_rangeinfo*>(p));
      break;
    case COMEDI_INSN: {
      d.counters.insn_ioctls += 1;
      const auto* user = static_cast<const comedi_insn*>(p);
      if (user == nullptr) {
        ret = -EFAULT;
        break;
      }
      // The kernel works on a copy: the clamp of n is not visible to the caller.
      comedi_insn insn = *user;
      insn.n = std::min(insn.n, kMaxSamples);
      ret = run_insns(d, file_id, &insn, 1);
      if (ret >= 0) ret = insn.n;
      break;
    }
    case COMEDI_INSNLIST: {
      d.counters.insnlist_ioctls += 1;
      auto* list = static_cast<comedi_insnlist*>(p);
      if (list == nullptr || (list->n_insns > 0 && list->insns == nullptr)) {
        ret = -EFAULT;
        break;
      }
      ret = list->n_insns;
      for (unsigned i = 0; i < list->n_insns; ++i) {
        if (list->insns[i].n > kMaxSamples) ret = -EINVAL;
      }
      if (ret >= 0) ret = run_insns(d, file_id, list->insns, list->n_insns);
      break;
    }
    case COMEDI_LOCK:
      ret = do_lock(d, file_id, arg);
      break;
    case COMEDI_UNLOCK:
      ret = do_unlock(d, file_id, arg);
      break;
    case COMEDI_CANCEL:
      ret = -EINVAL;  // the kernel's answer for a subdevice without async support, or none at all
      break;
    case COMEDI_POLL:
      ret = do_poll(d, file_id, arg);
      break;
    case COMEDI_SETRSUBD:
    case COMEDI_SETWSUBD:
      ret = -EINVAL;  // only subdevices with SDF_CMD_READ / SDF_CMD_WRITE qualify
      break;
    case COMEDI_CMD:
    case COMEDI_CMDTEST: {
      const auto* cmd = static_cast<const comedi_cmd*>(p);
      if (cmd == nullptr) {
        ret = -EFAULT;
      } else {
        ret = cmd->subdev >= d.board->n_subdevices ? -EINVAL : -EIO;  // no commands
      }
      break;
    }
    case COMEDI_BUFCONFIG: {
      auto* bc = static_cast<comedi_bufconfig*>(p);
      if (bc == nullptr) {
        ret = -EFAULT;
      } else if (bc->subdevice >= d.board->n_subdevices) {
        ret = -EINVAL;
      } else {
        bc->size = 0;  // no async buffer
        bc->maximum_size = 0;
        ret = 0;
      }
      break;
    }
    case COMEDI_BUFINFO: {
      auto* bi = static_cast<comedi_bufinfo*>(p);
      if (bi == nullptr) {
        ret = -EFAULT;
      } else if (bi->subdevice >= d.board->n_subdevices) {
        ret = -EINVAL;
      } else {
        bi->bytes_read = 0;
        bi->buf_write_ptr = 0;
        bi->buf_read_ptr = 0;
        bi->buf_write_count = 0;
        bi->buf_read_count = 0;
        bi->bytes_written = 0;
        ret = 0;
      }
      break;
    }
    case COMEDI_DEVCONFIG:
      ret = -EPERM;  // needs CAP_SYS_ADMIN, and the fake board is always attached
      break;
    default:
      break;
  }
  d.counters.ioctls += 1;
  trace(d, "ioctl", request, static_cast<unsigned>(arg), ret);
  return ret;
}

void release_file(Device& d, int file_id) noexcept {
  for (int& owner : d.lock_owner) {
    if (owner == file_id) owner = 0;
  }
}

}  // namespace fakecomedi
