#!/usr/bin/env python3
"""End-to-end runs of the real `flexctl run --backend sim` binary in real time (a
hardware-in-the-loop run on the simulated rig): every way a run ends, each as its own ctest case.

usage: run_e2e.py FLEXCTL CASE

CASE is one of the keys of CASES below (fault kinds of sim.fault.* per channel, the angle and
vibration limits, SIGINT/SIGTERM mid-run, a clean end, safe-outputs, a full disk, the 60 s
run).
Exit 0 when the case behaves as specified, 1 (with the reasons) when not.

Every run checks what the end of a run must leave behind, whatever ended it (docs/outputs.md):
the exit code (0 clean end or signal, 3 fault), a whole telemetry CSV (comment lines, header,
rows, the `# dropped N records` trailer, a final newline) whose sample column has no gap and whose
last row has both outputs at 0 V, the JSON `loop` object agreeing with the CSV, and after a fault
a fault report that names the fault and holds the cycles up to the faulted sample. Nothing here
asserts a wall-clock time: waits are bounded only to catch a hung binary.
"""
import csv
import io
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time

# lab-rig (the default preset): 16-bit DAQ on +-10 V behind amplifiers of 2.4 V/V (motor) and
# 20 V/V (PZT), Ts = 10 ms.
TS_S = 0.01
LSB_V = 20.0 / 65535.0
MOTOR_GAIN = 2.4
PZT_GAIN = 20.0
# 0 V falls between two DAC codes (the maxdata denominator of comedi's conversion), so a 0 V
# write reaches the actuator as up to half a code times the amplifier gain.
ZERO_MOTOR_V = 0.5 * LSB_V * MOTOR_GAIN
ZERO_PZT_V = 0.5 * LSB_V * PZT_GAIN

HISTORY = 50  # supervisor.history_cycles of these runs: the cycles the fault report must hold
# Only catches a binary that hangs; the runs last a few seconds.
HANG_GUARD_S = 120

HEADER_START = ["sample", "t_s", "theta_deg", "tip_mm", "v_theta_v", "v_oc_v", "v_m_v", "v_p_v",
                "status"]


class Failure(Exception):
    pass


def demand(ok, msg):
    if not ok:
        raise Failure(msg)


def base_args(out_dir, seconds, *more):
    return ["run", "--backend", "sim", "--scheme", "MP", "--duration", str(seconds), "--json",
            "--out", out_dir, "--set", "loop.realtime=best_effort",
            "--set", f"supervisor.history_cycles={HISTORY}"] + list(more)


def sets(**kv):
    out = []
    for k, v in kv.items():
        out += ["--set", f"{k.replace('__', '.')}={v}"]
    return out


class Telemetry:
    """The CSV as docs/outputs.md specifies it, parsed strictly."""

    def __init__(self, path):
        with open(path, newline="") as f:
            self.text = f.read()
        demand(self.text.endswith("\n"), "telemetry does not end with a newline (cut short)")
        lines = self.text.split("\n")[:-1]
        self.comments = []
        i = 0
        while i < len(lines) and lines[i].startswith("#"):
            self.comments.append(lines[i])
            i += 1
        demand(i < len(lines), "telemetry has no header row")
        self.header = lines[i].split(",")
        demand(self.header[:len(HEADER_START)] == HEADER_START,
               f"header row {self.header[:len(HEADER_START)]} is not {HEADER_START}")
        body = []
        self.tail = []
        for line in lines[i + 1:]:
            if line.startswith("#"):
                self.tail.append(line)
            else:
                demand(not self.tail, f"row after the trailer: {line}")
                body.append(line)
        self.rows = list(csv.DictReader(io.StringIO("\n".join([lines[i]] + body) + "\n")))
        for r in self.rows:
            demand(None not in r and all(v is not None for v in r.values()),
                   f"row with a wrong number of cells: {r}")
        demand(any(c.startswith("# start_time: ") for c in self.comments), "no start_time line")
        demand(any(c.startswith("# period_s: ") for c in self.comments), "no period_s line")
        demand(any(c.startswith("# units: ") for c in self.comments), "no units line")
        demand(len(self.tail) >= 1 and self.tail[-1].startswith("# dropped "),
               f"no dropped-records trailer, tail {self.tail}")
        self.dropped = int(self.tail[-1].split()[2])

    def samples(self):
        return [int(r["sample"]) for r in self.rows]


def check_csv(tel, loop, at_rest=True):
    """The telemetry is complete and, unless told otherwise, ends at rest; returns the last row."""
    demand(tel.rows, "telemetry has no rows")
    s = tel.samples()
    demand(s == list(range(s[0], s[0] + len(s))) and s[0] == 0,
           f"sample column has a gap or does not start at 0: first {s[:3]} last {s[-3:]}")
    demand(tel.dropped == 0, f"trailer reports {tel.dropped} dropped records")
    demand(loop["telemetry_dropped"] == 0, f"--json reports {loop['telemetry_dropped']} drops")
    demand(len(tel.rows) == loop["cycles"],
           f"{len(tel.rows)} rows for {loop['cycles']} cycles in --json")
    last = tel.rows[-1]
    vm, vp = float(last["v_m_v"]), float(last["v_p_v"])
    demand(not at_rest or abs(vm) <= ZERO_MOTOR_V and abs(vp) <= ZERO_PZT_V,
           f"last row (sample {last['sample']}, status {last['status']}) is not at 0 V: "
           f"v_m {vm} V, v_p {vp} V")
    # The run really drove the outputs before it ended (else 0 V at the end proves nothing).
    demand(any(abs(float(r["v_m_v"])) > 10 * ZERO_MOTOR_V for r in tel.rows[:-1]),
           "the run never drove the motor")
    return last


def start(flexctl, args):
    return subprocess.Popen([flexctl] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def finish(proc):
    try:
        out, err = proc.communicate(timeout=HANG_GUARD_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise Failure(f"flexctl hung; stderr: {err}")
    return proc.returncode, out, err


def run(flexctl, args):
    return finish(start(flexctl, args))


def parse_json(out, err):
    try:
        return json.loads(out)
    except json.JSONDecodeError:
        raise Failure(f"stdout is not one JSON object: {out!r}; stderr: {err}")


def check_no_fault_report(out_dir, loop, rc, err, exit_reason):
    demand(rc == 0, f"exit code {rc}, expected 0; stderr: {err}")
    demand(loop["exit"] == exit_reason and loop["fault"] == "none",
           f"--json loop exit {loop['exit']} fault {loop['fault']}, expected {exit_reason}")
    demand(not os.path.exists(os.path.join(out_dir, "fault_report.txt")),
           "a fault report after a clean end")


def check_fault(flexctl, out_dir, args, fault, names=None, zeroed=True):
    rc, out, err = run(flexctl, args)
    demand(rc == 3, f"exit code {rc}, expected 3 (fault); stderr: {err}")
    loop = parse_json(out, err)["loop"]
    demand(loop["exit"] == "fault" and loop["fault"] == fault,
           f"--json loop exit {loop['exit']} fault {loop['fault']}, expected fault {fault}")
    tel = Telemetry(os.path.join(out_dir, "telemetry.csv"))
    last = check_csv(tel, loop, at_rest=zeroed)
    demand(last["status"] == "fault" and last["fault"] == fault,
           f"last row status {last['status']} fault {last['fault']}, expected fault {fault}")
    demand(all(r["fault"] == "none" for r in tel.rows[:-1]),
           "rows before the last already carry a fault: the run went on after it latched")

    # The report file: names the fault (and the channel), holds the cycles up to the faulted
    # sample, oldest first, with the telemetry's own columns and values.
    path = os.path.join(out_dir, "fault_report.txt")
    demand(os.path.exists(path), "no fault_report.txt in the output directory")
    with open(path) as f:
        report = f.read()
    lines = report.split("\n")
    keys = dict(l.split(": ", 1) for l in lines if ": " in l and not l.startswith("#")
                and "," not in l.split(": ", 1)[0])
    demand(keys.get("fault") == fault, f"report names fault {keys.get('fault')}, not {fault}")
    demand(keys.get("description", "").startswith(fault + ":"),
           f"report description {keys.get('description')!r}")
    if names is not None:
        demand(names in keys["description"],
               f"report description {keys['description']!r} does not say {names!r}")
    fault_sample = int(last["sample"])
    demand(keys.get("sample") == str(fault_sample),
           f"report sample {keys.get('sample')}, last telemetry row {fault_sample}")
    expected = min(HISTORY, fault_sample + 1)
    demand(keys.get("cycles", "").startswith(f"{expected} "),
           f"report holds {keys.get('cycles')} cycles, expected {expected}")
    at = lines.index(",".join(tel.header))
    hist = list(csv.DictReader(io.StringIO("\n".join(lines[at:]))))
    demand([int(r["sample"]) for r in hist] ==
           list(range(fault_sample - expected + 1, fault_sample + 1)),
           f"report cycles are samples {[r['sample'] for r in hist][:3]}.. "
           f"{[r['sample'] for r in hist][-3:]}, not the {expected} up to {fault_sample}")
    demand(hist == tel.rows[-expected:], "report cycles differ from the telemetry rows")

    outputs = keys.get("outputs", "")
    if zeroed:
        demand(outputs == f"0 V written to every output in sample {fault_sample}",
               f"report outputs line {outputs!r}")
    else:
        demand(outputs.startswith(f"writing 0 V failed in sample {fault_sample}"),
               f"report outputs line {outputs!r} does not say that zeroing failed")

    # The log says which fault it was, whether the outputs are at 0 V, and where the report is.
    demand(f"fault {fault}: " in err and path in err, f"log lacks the fault or the report: {err}")
    demand(("outputs set to 0 V" in err) == zeroed and ("writing 0 V failed" in err) != zeroed,
           f"log misstates the outputs: {err}")
    print(f"{fault} in sample {fault_sample} (t {last['t_s']} s); "
          f"{err.strip().splitlines()[-1]}")
    return tel


def case_sim_fault(kind, channel=None, fault=None, at_s=1.0, zeroed=True, **more):
    def case(flexctl, out_dir):
        extra = sets(sim__fault__kind=kind, sim__fault__at_s=at_s, **more)
        if channel is not None:
            extra += sets(sim__fault__channel=channel)
        # The supervisor calls the strain input the vibration channel.
        named = {"theta": " theta input ", "strain": " vibration input "}.get(channel)
        tel = check_fault(flexctl, out_dir, base_args(out_dir, 5, *extra), fault, named, zeroed)
        if not zeroed:
            # The card took no write from the fault on: the last row records the outputs it
            # kept, those of the sample before, not a 0 V it never reached.
            last, before = tel.rows[-1], tel.rows[-2]
            demand((last["v_m_v"], last["v_p_v"]) == (before["v_m_v"], before["v_p_v"]),
                   f"last row v_m {last['v_m_v']} v_p {last['v_p_v']}, the outputs held "
                   f"v_m {before['v_m_v']} v_p {before['v_p_v']}")
            demand(last["write_io"] == "write_error", f"last row write_io {last['write_io']}")
    return case


def case_angle_limit(flexctl, out_dir):
    # A motor disturbance past what the amplifier can cancel (24 V) drives the joint on through
    # the limit (60 deg, the identification travel limit's default, which must not exceed it)
    # while it heads for the 45 deg setpoint.
    extra = sets(supervisor__theta_limit_deg=60, sim__motor_disturbance_v=40,
                 sim__motor_disturbance_start_s=1.0)
    check_fault(flexctl, out_dir, base_args(out_dir, 5, *extra), "angle_limit",
                "|theta| = ")


def case_vibration_limit(flexctl, out_dir):
    # The strain signal of the 45 deg rotation peaks near 0.27 V some 0.2 s into the run.
    extra = sets(supervisor__vibration_limit_v=0.2)
    check_fault(flexctl, out_dir, base_args(out_dir, 5, *extra), "vibration_limit",
                "|vibration signal| = ")


def case_clean_end(flexctl, out_dir):
    seconds = 2
    rc, out, err = run(flexctl, base_args(out_dir, seconds))
    loop = parse_json(out, err)["loop"]
    check_no_fault_report(out_dir, loop, rc, err, "duration_elapsed")
    tel = Telemetry(os.path.join(out_dir, "telemetry.csv"))
    last = check_csv(tel, loop)
    n = round(seconds / TS_S)
    demand(len(tel.rows) == n, f"{len(tel.rows)} rows for {seconds} s at Ts {TS_S} s, not {n}")
    demand(last["status"] == "safe", f"last row status {last['status']}, expected safe")
    print(f"{len(tel.rows)} rows, last sample {last['sample']} {last['status']} at "
          f"v_m {last['v_m_v']} V v_p {last['v_p_v']} V")


def case_full_disk(flexctl, out_dir):
    # The CSV cannot grow past 48 KiB (RLIMIT_FSIZE, as a full disk would refuse it; SIGXFSZ
    # ignored so that the write fails instead of killing the process): the run must end as a
    # telemetry_write fault, exit 3, with a CSV of whole rows only.
    limit = 48 * 1024

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))

    proc = subprocess.Popen([flexctl] + base_args(out_dir, 20), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=limited)
    rc, out, err = finish(proc)
    demand(rc == 3, f"exit code {rc}, expected 3; stderr: {err}")
    loop = parse_json(out, err)["loop"]
    demand(loop["exit"] == "fault" and loop["fault"] == "telemetry_write",
           f"--json loop exit {loop['exit']} fault {loop['fault']}, expected telemetry_write")
    demand("File too large" in err, f"the log does not say why: {err}")
    path = os.path.join(out_dir, "telemetry.csv")
    demand(os.path.getsize(path) <= limit, f"the CSV is {os.path.getsize(path)} bytes")
    with open(path) as f:
        text = f.read()
    demand(text.endswith("\n"), "the CSV ends inside a row")
    rows = list(csv.reader(line for line in text.splitlines() if not line.startswith("#")))
    header, body = rows[0], rows[1:]
    demand(len(body) > 0, "no row reached the file")
    for i, r in enumerate(body):
        demand(len(r) == len(header) and int(r[0]) == i, f"row {i} is not whole and in order: {r}")
    print(f"{len(body)} whole rows in {os.path.getsize(path)} bytes, then {loop['fault']}")


def wait_for_rows(path, n, proc):
    """Blocks until the telemetry file holds n rows (the writer flushes as it goes)."""
    end = time.monotonic() + HANG_GUARD_S
    while time.monotonic() < end:
        demand(proc.poll() is None, f"flexctl exited early: {proc.returncode}")
        if os.path.exists(path):
            with open(path) as f:
                rows = sum(1 for line in f if line[:1].isdigit())
            if rows >= n:
                return
        time.sleep(0.05)
    raise Failure(f"the telemetry never reached {n} rows")


def case_signal(sig):
    def case(flexctl, out_dir):
        # The duration only ends a run the signal failed to stop.
        proc = start(flexctl, base_args(out_dir, 60))
        csv_path = os.path.join(out_dir, "telemetry.csv")
        # Mid-run: well into the rotation, the motor is driving.
        wait_for_rows(csv_path, 100, proc)
        proc.send_signal(sig)
        rc, out, err = finish(proc)
        loop = parse_json(out, err)["loop"]
        check_no_fault_report(out_dir, loop, rc, err, "signal")
        tel = Telemetry(csv_path)
        last = check_csv(tel, loop)
        demand(last["status"] == "safe", f"last row status {last['status']}, expected safe")
        demand(len(tel.rows) < 6000, "the signal did not end the run early")
        print(f"{signal.Signals(sig).name} after {len(tel.rows)} rows: last sample "
              f"{last['sample']} {last['status']} at v_m {last['v_m_v']} V v_p {last['v_p_v']} V")
    return case


def case_safe_outputs(flexctl, out_dir):
    rc, out, err = run(flexctl, ["safe-outputs", "--backend", "sim"])
    demand(rc == 0, f"safe-outputs exited {rc}: {err}")
    demand("0 V written to every output (sim)" in err, f"safe-outputs log: {err}")
    print(err.strip())


def case_hil_60s(flexctl, out_dir):
    seconds = 60
    # This case is about the telemetry (no gap, no drop, the final 0 V row), not latency: a
    # shared CI machine can starve the loop for several periods in a row, which must not turn
    # into an overrun-burst fault here (the slow_read case tests that fault).
    rc, out, err = run(flexctl, ["run", "--backend", "sim", "--scheme", "MP", "--duration",
                                 str(seconds), "--json", "--out", out_dir,
                                 "--set", "loop.overrun_burst=1000000"])
    loop = parse_json(out, err)["loop"]
    check_no_fault_report(out_dir, loop, rc, err, "duration_elapsed")
    tel = Telemetry(os.path.join(out_dir, "telemetry.csv"))
    last = check_csv(tel, loop)
    n = round(seconds / TS_S)
    demand(len(tel.rows) == n and loop["cycles"] == n,
           f"{len(tel.rows)} rows, {loop['cycles']} cycles for {seconds} s at {TS_S} s, not {n}")
    demand(last["status"] == "safe", f"last row status {last['status']}, expected safe")
    late = loop["wake_latency_us"]
    # Reported, not asserted: latency on a shared machine is not a property of the code.
    print(f"{len(tel.rows)} rows, {loop['telemetry_dropped']} dropped, {loop['overruns']} overruns, "
          f"wake latency p50 {late['p50']} us p99 {late['p99']} us max {late['max']} us, "
          f"sched_fifo {loop['sched_fifo']}, memory_locked {loop['memory_locked']}")


CASES = {
    "clean_end": case_clean_end,
    "sigint": case_signal(signal.SIGINT),
    "sigterm": case_signal(signal.SIGTERM),
    # A few hundred samples of noise-free history would be dull: stuck trips after
    # stuck_samples identical readings of a noisy (0.5 mV on 0.3 mV codes) channel.
    "stuck_theta": case_sim_fault("stuck", "theta", "sensor_stuck", supervisor__stuck_samples=20),
    "stuck_strain": case_sim_fault("stuck", "strain", "sensor_stuck",
                                   supervisor__stuck_samples=20),
    "rail_theta": case_sim_fault("rail", "theta", "sensor_rail"),
    "rail_strain": case_sim_fault("rail", "strain", "sensor_rail"),
    "nan_theta": case_sim_fault("nan", "theta", "non_finite_input"),
    "nan_strain": case_sim_fault("nan", "strain", "non_finite_input"),
    # Read and write errors fail the whole DAQ transfer: sim.fault.channel does not apply.
    "read_error": case_sim_fault("read_error", None, "daq_read_error"),
    # The sim's write_error is permanent: no write reaches the amplifiers, 0 V neither, so this
    # process cannot zero them (ExecStopPost safe-outputs, a fresh process, is the remedy) and
    # must say so instead of recording 0 V.
    "write_error": case_sim_fault("write_error", None, "daq_write_error", zeroed=False),
    # Every read from 1 s on takes 25 ms, 2.5 periods: every wake is late, 5 in a row trip.
    "slow_read": case_sim_fault("slow_read", None, "overrun_burst", sim__fault__slow_read_ms=25,
                                loop__overrun_burst=5),
    "angle_limit": case_angle_limit,
    "vibration_limit": case_vibration_limit,
    "safe_outputs": case_safe_outputs,
    "full_disk": case_full_disk,
    "hil_60s": case_hil_60s,
}


def main(argv):
    if len(argv) != 3 or argv[2] not in CASES:
        print(__doc__, file=sys.stderr)
        return 2
    flexctl, case = argv[1:]
    with tempfile.TemporaryDirectory(prefix=f"flexctl-e2e-{case}-") as tmp:
        out_dir = os.path.join(tmp, "out")
        try:
            CASES[case](flexctl, out_dir)
        except Failure as e:
            print(f"FAIL {case}: {e}")
            return 1
    print(f"ok {case}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
