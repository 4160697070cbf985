#pragma once

// Internals of the fake Comedi device: board profiles, the per-device state and the kernel ioctl
// ABI emulation. Callers hold the fake's one mutex (interpose.cpp) around every function here.

#include <comedi.h>
#include <sys/ioctl.h>  // comedi.h uses _IOR/_IOW without including it
#include <time.h>

#include <cstdint>

#include "fakecomedi.h"

namespace fakecomedi {

inline constexpr unsigned kMaxSubdevices = 14;
inline constexpr unsigned kMaxChannels = 1024;  // the M-series EEPROM has 1024 byte channels
inline constexpr unsigned kMaxAiChannels = 16;
inline constexpr unsigned kMaxAoChannels = 8;
inline constexpr unsigned kMaxAiRanges = 4;

/// What a subdevice does when instructions reach it.
enum class Role : std::uint8_t {
  kUnused,      // EIO on every instruction
  kAi,          // INSN_READ converts the pin voltage
  kAo,          // INSN_WRITE drives the pin, INSN_READ reads the code back
  kDio,         // INSN_BITS, INSN_CONFIG (DIO_INPUT/OUTPUT/QUERY), READ/WRITE of one line
  kConfigOnly,  // CALIB, SERIAL: only INSN_CONFIG exists, and no config id is supported
  kRegister,    // EEPROM, counters: READ returns the value last written (EEPROM: read only)
};

struct SubdeviceSpec {
  Role role = Role::kUnused;
  unsigned type = COMEDI_SUBD_UNUSED;  // COMEDI_SUBD_*
  unsigned n_chan = 0;
  unsigned flags = 0;  // static SDF_* flags
  lsampl_t maxdata = 0;
  unsigned len_chanlist = 1;
  const comedi_krange* ranges = nullptr;
  unsigned n_ranges = 0;
  bool writable = false;  // kRegister: INSN_WRITE allowed
};

/// v_seen = (1 + gain) v + offset_v: the board's analog error (AI per range, AO per channel).
struct AnalogError {
  double gain = 0.0;
  double offset_v = 0.0;
};

enum class Wiring : std::uint8_t { kNone, kLoopback, kBeam };

struct BoardProfile {
  const char* key;     // FAKECOMEDI_BOARD
  const char* driver;  // devinfo.driver_name
  const char* board;   // devinfo.board_name
  unsigned n_subdevices;
  SubdeviceSpec subdevices[kMaxSubdevices];
  unsigned ai;         // index of the AI subdevice
  unsigned ao;         // index of the AO subdevice
  bool code_loopback;  // loopback wiring returns AO codes (the comedi_test driver)
  Wiring default_wiring;
  AnalogError ai_error[kMaxAiRanges];
  AnalogError ao_error[kMaxAoChannels];
};

/// nullptr for an unknown key.
const BoardProfile* find_board(const char* key) noexcept;

class BeamLink;

/// One injected error source (FAKECOMEDI_READ or FAKECOMEDI_WRITE).
struct Injection {
  int err = 0;
  unsigned long after = 0;
  unsigned long count = 0;
  unsigned long seen = 0;    // matching ioctls since the injection was armed
  unsigned long failed = 0;  // of which failed
};

/// The emulated board behind one device node.
struct Device {
  char path[256] = {};
  unsigned minor = 0;
  int root_fd = -1;  // memfd every open of this node reopens (so flock() sees one file)

  const BoardProfile* board = nullptr;
  Wiring wiring = Wiring::kNone;
  BeamLink* beam = nullptr;  // owned; created on first use of the beam wiring

  std::uint32_t values[kMaxSubdevices][kMaxChannels] = {};  // AO codes, DIO lines, registers
  std::uint32_t dio_output[kMaxSubdevices] = {};            // bit i: line i is an output
  unsigned ao_range[kMaxAoChannels] = {};
  int lock_owner[kMaxSubdevices] = {};  // open-file id holding COMEDI_LOCK, 0 = none

  bool pinned[kMaxAiChannels] = {};
  double pinned_v[kMaxAiChannels] = {};

  Injection inject[2];
  long latency_ns = 0;
  double step_ms = 0.0;  // 0: plant time follows CLOCK_MONOTONIC
  bool clock_started = false;
  timespec last_advance{};

  fakecomedi_counters counters{};
  bool trace = false;
};

/// Board state from its profile: AO at mid-scale, DIO inputs, no locks (pins, injection, latency
/// and step mode are cleared too). Keeps path, minor, root_fd and the BeamLink allocation.
void reset_device(Device& d, const BoardProfile& board, Wiring wiring) noexcept;

/// Pin voltage of AO channel `ch` from its code, range and the board's error [V].
double ao_pin_volts(const Device& d, unsigned ch) noexcept;

/// Emulates one ioctl of the open file `file_id` (> 0). Returns the kernel's non-negative result
/// or -errno. Allocation-free.
long device_ioctl(Device& d, int file_id, unsigned request, unsigned long arg) noexcept;

/// Drops the locks of an open file whose last descriptor closed (the kernel's release()).
void release_file(Device& d, int file_id) noexcept;

// Beam plant wiring (beam_link.cpp).

/// Creates the beam link with the lab-rig plant and amplifiers; nullptr (and a message on
/// stderr) if the plant cannot be built.
BeamLink* make_beam_link() noexcept;
void reset_beam(BeamLink& beam) noexcept;
/// Advances the plant by dt_s [s] with the AO pin voltages held; returns the sub-steps taken.
unsigned long advance_beam(BeamLink& beam, double dt_s, double ao0_v, double ao1_v) noexcept;
/// Sensor voltage the plant puts on AI `channel` (0: V_theta, 1: V_vib, else 0) [V].
double beam_sensor_volts(const BeamLink& beam, unsigned channel) noexcept;
void beam_state(const BeamLink& beam, fakecomedi_plant_state& out) noexcept;

}  // namespace fakecomedi
