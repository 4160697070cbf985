#ifndef FLEXCTL_TESTS_FAKECOMEDI_H
#define FLEXCTL_TESTS_FAKECOMEDI_H

/* Test hooks of the fake Comedi device (tests only, never installed).
 *
 * The fake interposes the libc calls libcomedi makes on the configured device nodes (open, close,
 * ioctl, fstat, ...) and emulates the kernel's ioctl ABI on a memfd-backed descriptor, so the
 * real libcomedi from the distribution runs against a simulated board. It is linked into test
 * executables (link-time interposition) or LD_PRELOADed as libfakecomedi.so into a program.
 *
 * Boards (FAKECOMEDI_BOARD):
 *   comedi_test  driver and board "comedi_test": subdevice 0 AI, 8 ch, 16 bit, +-10 / +-5 V;
 *                subdevice 1 AO, 8 ch, same ranges. AI channel i returns the last code written to
 *                AO channel i (the kernel driver's loopback); no calibration error. The default.
 *   ni-6221      driver "ni_pcimio", board "pci-6221": the 14-subdevice M-series map
 *                (0 AI 16 ch +-10/+-5/+-1/+-0.2 V, 1 AO 2 ch +-10 V, both SDF_SOFT_CALIBRATED;
 *                2 DIO, 3/4/8 UNUSED, 5 CALIB, 6 EEPROM, 7 PFI, 9 SERIAL, 10 RTSI, 11/12
 *                counters, 13 frequency output) with a deliberate gain and offset error on every
 *                AI range and every AO channel, corrected by the committed calibration file
 *                tests/comedi/fixtures/ni_pcimio_pci-6221_comedi0.
 *   Both are synchronous only: no SDF_CMD, CMD/CMDTEST fail with EIO like a board without
 *   commands, read_subdevice and write_subdevice are -1.
 *
 * Wiring (FAKECOMEDI_PLANT, default "beam" on ni-6221, "loopback" on comedi_test):
 *   beam      the lab-rig beam plant (hal::SimPlant with the plant_params.hpp defaults and
 *             vibration_sensor = kStrainGauge, 1 ms sub-steps, no noise) behind the lab-rig
 *             amplifiers (motor 2.4 V/V limited to +-24 V, PZT 20 V/V limited to +-200 V):
 *             AO 0 -> motor amplifier, AO 1 -> PZT amplifier, AI 0 <- potentiometer V_theta,
 *             AI 1 <- strain bridge amplifier; the other AI channels read 0 V.
 *   loopback  comedi_test: AI i returns the code of AO i. ni-6221: AI i (i < 2) sees the
 *             voltage of AO i, both through the board's analog error model.
 *   none      every AI input is at 0 V.
 *   fakecomedi_set_ai_volts() pins an input to a voltage whatever the wiring.
 *
 * Plant time: with FAKECOMEDI_STEP_MS unset, the plant advances by the CLOCK_MONOTONIC time
 * elapsed since the previous INSN/INSNLIST ioctl that touched the AI or AO subdevice (at most
 * 10 s per ioctl), under the AO voltages held since the last write. With FAKECOMEDI_STEP_MS=T,
 * every INSN/INSNLIST ioctl that reads the AI subdevice advances it by exactly T ms (whole
 * 1 ms sub-steps, the remainder carried), which makes runs deterministic. The first AI-reading
 * ioctl after a reset only starts the clock (t = 0), like the sim backend's first read().
 *
 * Environment (read at first use and by fakecomedi_reset()):
 *   FAKECOMEDI_PATHS       device nodes to fake, ':' or ',' separated (default /dev/comedi0);
 *                          the minor number is the path's trailing digits
 *   FAKECOMEDI_BOARD       comedi_test | ni-6221
 *   FAKECOMEDI_PLANT       beam | loopback | none
 *   FAKECOMEDI_STEP_MS     fixed plant step per AI-reading ioctl [ms] (> 0)
 *   FAKECOMEDI_LATENCY_US  extra latency of every subdevice instruction [us]
 *   FAKECOMEDI_INJECT      errors, ',' separated: read:EIO:after=100[:count=3|:count=forever]
 *                          (read = INSN_READ on the AI subdevice, write = INSN_WRITE on the AO
 *                          subdevice; errno by name or number; count defaults to 1)
 *   FAKECOMEDI_AI          pinned inputs, ',' separated: 0=1.25,3=-0.5 (channel=volts)
 *   FAKECOMEDI_AO_CODES    AO codes at power-up instead of mid-scale, ',' separated:
 *                          0=52000,1=9000 (channel=code), outputs a dead process left driven
 *   FAKECOMEDI_TRACE       1: one line per emulated ioctl on stderr
 * A malformed variable aborts the process with a message: a test must not run on a board it
 * did not ask for.
 *
 * The hooks act on the first device of FAKECOMEDI_PATHS. All are thread-safe (one mutex, the
 * same the emulation holds, like the kernel's per-device mutex).
 */

#ifdef __cplusplus
extern "C" {
#endif

/* Which instructions an injected error hits. */
enum fakecomedi_io {
  FAKECOMEDI_READ = 0, /* INSN_READ on the AI subdevice */
  FAKECOMEDI_WRITE = 1 /* INSN_WRITE on the AO subdevice */
};

/* `count` of fakecomedi_inject_errno() that never runs out. */
#define FAKECOMEDI_FOREVER (~0UL)

/* Calls and instructions the fake has served since the last reset. */
struct fakecomedi_counters {
  unsigned long opens;           /* successful opens of a fake node */
  unsigned long closes;          /* closes of the last descriptor of an open file */
  unsigned long ioctls;          /* every ioctl on a fake descriptor */
  unsigned long insn_ioctls;     /* COMEDI_INSN */
  unsigned long insnlist_ioctls; /* COMEDI_INSNLIST */
  unsigned long ai_reads;        /* INSN_READ instructions on the AI subdevice that succeeded */
  unsigned long ao_writes;       /* INSN_WRITE instructions on the AO subdevice that succeeded */
  unsigned long injected_errors; /* instructions failed by injection */
  unsigned long plant_substeps;  /* plant sub-steps taken */
};

/* What the beam plant really does (zero when the board is not wired to it). */
struct fakecomedi_plant_state {
  int wired;        /* 1 when the beam plant is connected */
  double t_s;       /* plant time [s] */
  double theta_rad; /* hub angle [rad] */
  double tip_m;     /* elastic tip deflection [m] */
  double motor_v;   /* voltage at the motor, after the amplifier [V] */
  double pzt_v;     /* voltage at the PZT films, after the amplifier [V] */
  double v_theta_v; /* potentiometer signal at AI 0 [V] */
  double v_vib_v;   /* strain bridge amplifier output at AI 1 [V] */
};

/* 1: the fake is linked or preloaded (a test's first assertion). */
int fakecomedi_active(void);

/* Back to the configuration of the environment: board, wiring, plant at rest, AO at mid-scale
 * code (0 V nominal), no pins, no injection, no latency, counters zero. Fails with -1 and errno
 * EBUSY while a fake node is open. */
int fakecomedi_reset(void);

/* Reset with this board ("comedi_test" or "ni-6221") and its default wiring. -1 with errno
 * EINVAL for an unknown board, EBUSY while a fake node is open. */
int fakecomedi_set_board(const char *board);

/* Change the wiring ("beam", "loopback", "none"); the plant restarts at rest. -1 / EINVAL. */
int fakecomedi_set_wiring(const char *wiring);

/* The current board's key ("comedi_test" or "ni-6221"). */
const char *fakecomedi_board(void);

/* Pin AI `channel` to `volts` at the pin (before the board's error model and the ADC).
 * -1 with errno EINVAL for a channel the board lacks or a non-finite voltage. */
int fakecomedi_set_ai_volts(unsigned channel, double volts);

/* Return AI `channel` to its wiring. -1 / EINVAL. */
int fakecomedi_release_ai(unsigned channel);

/* The voltage at AO `channel`'s pin (after the board's error model) [V]; NaN for a channel the
 * board lacks. */
double fakecomedi_ao_volts(unsigned channel);

/* The last code written to AO `channel` (mid-scale after a reset); ~0U for a missing channel. */
unsigned fakecomedi_ao_code(unsigned channel);

/* The next `count` ioctls that contain an instruction of kind `io`, after `after` such ioctls
 * have succeeded from now on, fail at that instruction with errno `err` (the instructions before
 * it in an INSNLIST have executed, as in the kernel). count = 0 clears. -1 / EINVAL on a bad
 * kind or err <= 0. */
int fakecomedi_inject_errno(int io, int err, unsigned long after, unsigned long count);

/* Extra latency of every subdevice instruction [ns] (0 = none). */
void fakecomedi_set_latency_ns(long ns);

/* Fixed plant step per AI-reading ioctl [ms]; 0 = the CLOCK_MONOTONIC time. -1 / EINVAL when
 * negative or not finite. */
int fakecomedi_set_step_ms(double ms);

/* Counters since the last reset. */
void fakecomedi_get_counters(struct fakecomedi_counters *out);

/* The beam plant's truth. */
void fakecomedi_get_plant_state(struct fakecomedi_plant_state *out);

#ifdef __cplusplus
}
#endif

#endif /* FLEXCTL_TESTS_FAKECOMEDI_H */
