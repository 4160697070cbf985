#!/usr/bin/env python3
"""End-to-end runs of the flexctl binary on the Comedi backend against the preloaded fake board
(ni-6221 profile wired to the lab-rig beam plant), beside the sim backend.

usage: e2e_flexctl.py FLEXCTL FAKE_PRELOAD CALIBRATION_FILE CASE

CASE is one of: metrics, read_eio, write_eio, rail, missing_device, bad_channel, safe_outputs,
held_by_service, killed_serve.
Exit 0 when the case behaves as specified, 1 (with the reason) when not.
"""
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

LSB_V = 20.0 / 65535.0  # one code of a 16-bit converter on +-10 V


def telemetry_rows(path):
    with open(path) as f:
        lines = [line for line in f if not line.startswith("#")]
    return list(csv.DictReader(lines))


def run(flexctl, args, env_extra, timeout=120):
    env = dict(os.environ)
    env.update(env_extra)
    return subprocess.run([flexctl] + args, env=env, capture_output=True, text=True,
                          timeout=timeout)


def comedi_env(preload, out_dir, **extra):
    env = {"LD_PRELOAD": preload, "FAKECOMEDI_BOARD": "ni-6221", "FAKECOMEDI_STEP_MS": "10",
           "FAKECOMEDI_AO_LOG": os.path.join(out_dir, "ao.log")}
    env.update(extra)
    return env


def comedi_args(calibration, out_dir, seconds, *more):
    return ["run", "--backend", "comedi", "--scheme", "MP", "--duration", str(seconds), "--json",
            "--out", out_dir, "--set", f"daq.calibration_file={calibration}",
            "--log-level", "warn"] + list(more)


def fail(msg):
    print(f"FAIL: {msg}")
    return 1


def check_zero_at_exit(out_dir, rows, faulted=True):
    last = rows[-1]
    # After a fault the faulted sample itself is recorded at 0 V; a clean end records its last
    # sample as a SAFE one that wrote 0 V, with what the card made of it: 0 V between two codes
    # plus the calibrated offset (the pins' bound below) times the amplifier gain.
    if faulted and (abs(float(last["v_m_v"])) > 0.0 or abs(float(last["v_p_v"])) > 0.0):
        return f"last telemetry row is not 0 V: v_m {last['v_m_v']} v_p {last['v_p_v']}"
    if not faulted and (last["status"] != "safe" or abs(float(last["v_m_v"])) > 1.5 * LSB_V * 2.4
                        or abs(float(last["v_p_v"])) > 1.5 * LSB_V * 20.0):
        return (f"last telemetry row is {last['status']} at v_m {last['v_m_v']} "
                f"v_p {last['v_p_v']}, not a safe row at 0 V")
    with open(os.path.join(out_dir, "ao.log")) as f:
        closes = [line.split() for line in f if line.startswith("close")]
    if not closes:
        return "the fake saw no close of the device"
    pins = {kv.split("=")[0]: float(kv.split("=")[1]) for kv in closes[-1][1:]}
    # 0 V falls between two codes (comedi's maxdata denominator): half a code, plus the board's
    # corrected offset error within one code.
    if abs(pins["ao0"]) > 1.5 * LSB_V or abs(pins["ao1"]) > 1.5 * LSB_V:
        return f"the fake's AO pins read {pins} after exit, not 0 V"
    return None


def case_metrics(flexctl, preload, cal, tmp):
    seconds = 3
    sim_dir = os.path.join(tmp, "sim")
    com_dir = os.path.join(tmp, "comedi")
    os.makedirs(com_dir)
    quiet = ["--set", "sim.noise.theta_v=0", "--set", "sim.noise.strain_v=0"]
    s = run(flexctl, ["run", "--backend", "sim", "--scheme", "MP", "--duration", str(seconds),
                      "--json", "--out", sim_dir, "--log-level", "warn"] + quiet, {})
    if s.returncode != 0:
        return fail(f"sim run exited {s.returncode}: {s.stderr}")
    c = run(flexctl, comedi_args(cal, com_dir, seconds), comedi_env(preload, com_dir))
    if c.returncode != 0:
        return fail(f"comedi run exited {c.returncode}: {c.stderr}")
    loop = json.loads(c.stdout)["loop"]
    if loop["telemetry_dropped"] != 0 or loop["exit"] != "duration_elapsed":
        return fail(f"comedi loop: {loop}")
    sim_rows = telemetry_rows(os.path.join(sim_dir, "telemetry.csv"))
    com_rows = telemetry_rows(os.path.join(com_dir, "telemetry.csv"))
    n = min(len(sim_rows), len(com_rows))
    if n < seconds * 100:
        return fail(f"only {n} common samples")
    worst_theta = max(abs(float(a["v_theta_v"]) - float(b["v_theta_v"]))
                      for a, b in zip(sim_rows[:n], com_rows[:n]))
    worst_vib = max(abs(float(a["v_oc_v"]) - float(b["v_oc_v"]))
                    for a, b in zip(sim_rows[:n], com_rows[:n]))
    peak_vib = max(abs(float(a["v_oc_v"])) for a in sim_rows[:n])
    print(f"samples {n}: max |dV_theta| {worst_theta * 1e3:.3f} mV ({worst_theta / LSB_V:.1f} LSB), "
          f"max |dV_vib| {worst_vib * 1e3:.3f} mV of a {peak_vib * 1e3:.1f} mV peak")
    # Both backends quantise at 16 bits; the comedi path adds the board's calibrated residual
    # (within one code) and the closed loop reacts to those codes. Over 3 s of an MP rotation
    # the measured angle stays within a few codes (8 LSB = 2.4 mV = 0.35 deg) and the strain
    # signal within 10 % of its peak.
    if worst_theta > 8 * LSB_V:
        return fail(f"V_theta differs by {worst_theta} V")
    if worst_vib > 0.1 * peak_vib + 8 * LSB_V:
        return fail(f"V_vib differs by {worst_vib} V")
    err = check_zero_at_exit(com_dir, com_rows, faulted=False)
    return fail(err) if err else 0


def case_fault(flexctl, preload, cal, tmp, **fake_env):
    c = run(flexctl, comedi_args(cal, tmp, 5), comedi_env(preload, tmp, **fake_env))
    if c.returncode != 3:
        return fail(f"expected exit 3 (fault), got {c.returncode}: {c.stderr}")
    rows = telemetry_rows(os.path.join(tmp, "telemetry.csv"))
    report = os.path.join(tmp, "fault_report.txt")
    if not os.path.exists(report):
        return fail("no fault report")
    err = check_zero_at_exit(tmp, rows)
    print(f"fault after {len(rows)} samples: {c.stderr.strip().splitlines()[-1]}")
    return fail(err) if err else 0


def case_safe_outputs(flexctl, preload, cal, tmp):
    # The board powers up with its outputs driven (about +5.9 V and -7.3 V), as a process that
    # died mid-run would leave them: pins at 0 V on close prove that this process wrote them.
    c = run(flexctl, ["safe-outputs", "--backend", "comedi", "--set",
                      f"daq.calibration_file={cal}", "--log-level", "info"],
            comedi_env(preload, tmp, FAKECOMEDI_AO_CODES="0=52000,1=9000"))
    if c.returncode != 0:
        return fail(f"safe-outputs exited {c.returncode}: {c.stderr}")
    if "0 V written to every output (comedi)" not in c.stderr:
        return fail(f"safe-outputs log: {c.stderr}")
    with open(os.path.join(tmp, "ao.log")) as f:
        closes = [line.split() for line in f if line.startswith("close")]
    if len(closes) != 1:
        return fail(f"expected one close of the device, the fake saw {len(closes)}")
    pins = {kv.split("=")[0]: float(kv.split("=")[1]) for kv in closes[0][1:]}
    # Half a code of 0 V between two codes, plus the board's corrected offset within one code.
    if abs(pins["ao0"]) > 1.5 * LSB_V or abs(pins["ao1"]) > 1.5 * LSB_V:
        return fail(f"the fake's AO pins read {pins} after safe-outputs, not 0 V")
    print(f"{c.stderr.strip()}; pins {pins}")
    return 0


def ask(sock_path, request, timeout=5.0):
    """One request line to the service, its answer line as an object."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        s.connect(sock_path)
        s.sendall((json.dumps(request) + "\n").encode())
        answer = b""
        while not answer.endswith(b"\n"):
            chunk = s.recv(65536)
            if not chunk:
                break
            answer += chunk
    return json.loads(answer)


def start_serve(flexctl, cal, tmp, state, sock, env_extra):
    env = dict(os.environ)
    env.update(env_extra)
    p = subprocess.Popen([flexctl, "--set", f"daq.calibration_file={cal}", "--log-level", "warn",
                          "serve", "--backend", "comedi", "--socket", sock, "--state-dir", state],
                         env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # Bounds only turn a service that never comes up into a failure; nothing is timed.
    for _ in range(600):
        if p.poll() is not None:
            raise RuntimeError(f"serve exited {p.returncode}: {p.stderr.read()}")
        if os.path.exists(sock):
            try:
                if ask(sock, {"cmd": "hello"})["ok"]:
                    return p
            except OSError:
                pass
        time.sleep(0.05)
    p.kill()
    raise RuntimeError("serve did not answer on its socket")


def case_killed_serve(flexctl, preload, cal, tmp):
    # SIGKILL of the service in mid-run: nothing of it runs again, so what is left must already
    # be safe or made safe from outside: the telemetry it had handed to the kernel, the unit's
    # ExecStopPost (safe-outputs) for the pins, and the next service for the run's record.
    state, sock = os.path.join(tmp, "state"), os.path.join(tmp, "flexctl.sock")
    env = comedi_env(preload, tmp, FLEXCTL_RUNTIME_DIR=tmp)
    try:
        serve = start_serve(flexctl, cal, tmp, state, sock, env)
    except RuntimeError as e:
        return fail(str(e))
    a = ask(sock, {"cmd": "run", "scheme": "MP"})
    if not a.get("ok"):
        serve.kill()
        return fail(f"run refused: {a}")
    run_dir = a["job"]["run_dir"]
    sample = 0
    for _ in range(600):
        st = ask(sock, {"cmd": "status"})
        sample = st.get("job", {}).get("progress", {}).get("sample", 0)
        if sample >= 300:
            break
        time.sleep(0.05)
    os.kill(serve.pid, signal.SIGKILL)
    serve.wait()
    if sample < 300:
        return fail(f"the run did not get going (sample {sample})")
    # Flushed at least every second: at 10 ms a sample, the CSV reaches at least 100 samples
    # short of what the service reported just before the kill.
    rows = telemetry_rows(os.path.join(run_dir, "telemetry.csv"))
    header_len = len(rows[0]) if rows else 0
    for i, r in enumerate(rows):
        if len(r) != header_len or None in r.values() or int(r["sample"]) != i:
            return fail(f"telemetry row {i} is not a whole row in order: {r}")
    if not rows or int(rows[-1]["sample"]) < sample - 100:
        return fail(f"the CSV ends at sample {rows[-1]['sample'] if rows else None}, the service "
                    f"had reached {sample} before the kill")
    driven = abs(float(rows[-1]["v_m_v"])) > 0.0
    # ExecStopPost, against a board that holds driven outputs, as the killed service left them.
    c = run(flexctl, ["safe-outputs", "--backend", "comedi", "--set",
                      f"daq.calibration_file={cal}", "--log-level", "info"],
            comedi_env(preload, tmp, FAKECOMEDI_AO_CODES="0=52000,1=9000",
                       FLEXCTL_RUNTIME_DIR=tmp))
    if c.returncode != 0:
        return fail(f"safe-outputs exited {c.returncode}: {c.stderr}")
    with open(os.path.join(tmp, "ao.log")) as f:
        closes = [line.split() for line in f if line.startswith("close")]
    if not closes:
        return fail("safe-outputs did not close the device")
    pins = {kv.split("=")[0]: float(kv.split("=")[1]) for kv in closes[-1][1:]}
    if abs(pins["ao0"]) > 1.5 * LSB_V or abs(pins["ao1"]) > 1.5 * LSB_V:
        return fail(f"the fake's AO pins read {pins} after safe-outputs, not 0 V")
    # The restarted service: idle, nothing driven, and the run reported as interrupted.
    os.unlink(sock)
    try:
        serve = start_serve(flexctl, cal, tmp, state, sock, env)
    except RuntimeError as e:
        return fail(f"restart: {e}")
    st = ask(sock, {"cmd": "status"})
    serve.send_signal(signal.SIGTERM)
    serve.wait(timeout=30)
    if st.get("state") != "idle" or "job" in st:
        return fail(f"the restarted service is not idle: {st}")
    if st.get("interrupted_runs") != [run_dir]:
        return fail(f"interrupted_runs is {st.get('interrupted_runs')}, not [{run_dir}]")
    with open(os.path.join(run_dir, "run.json")) as f:
        manifest = json.load(f)
    if manifest.get("exit") != "interrupted":
        return fail(f"run.json exit is {manifest.get('exit')}")
    print(f"killed at sample {sample} (outputs {'driven' if driven else 'at 0 V'}); CSV valid to "
          f"sample {rows[-1]['sample']}; safe-outputs left {pins}; restarted idle, "
          f"interrupted_runs {st['interrupted_runs']}")
    return 0


def case_refused(flexctl, preload, cal, tmp, expect, *more):
    c = run(flexctl, comedi_args(cal, tmp, 1, *more), comedi_env(preload, tmp))
    if c.returncode != 2:
        return fail(f"expected exit 2, got {c.returncode}: {c.stderr}")
    if expect not in c.stderr:
        return fail(f"message lacks '{expect}': {c.stderr}")
    print(c.stderr.strip())
    return 0


def case_held_by_service(flexctl, preload, cal, tmp):
    """A local comedi run while flexctl serve holds the same device: refused before it touches
    the DAQ, naming the service and the --socket to use instead."""
    sock = os.path.join(tmp, "s.sock")
    state = os.path.join(tmp, "state")
    os.makedirs(state)
    env = dict(os.environ)
    env.update(comedi_env(preload, tmp, FLEXCTL_RUNTIME_DIR=tmp))
    serve = subprocess.Popen(
        [flexctl, "serve", "--backend", "comedi", "--socket", sock, "--state-dir", state,
         "--set", f"daq.calibration_file={cal}", "--set", "loop.realtime=best_effort",
         "--log-level", "warn"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(400):
            if os.path.exists(sock) or serve.poll() is not None:
                break
            time.sleep(0.05)
        if not os.path.exists(sock):
            return fail(f"serve on the fake board did not start: {serve.stderr.read()}")
        c = run(flexctl, comedi_args(cal, os.path.join(tmp, "local"), 1),
                comedi_env(preload, tmp, FLEXCTL_RUNTIME_DIR=tmp))
        if c.returncode != 2:
            return fail(f"expected exit 2, got {c.returncode}: {c.stderr}")
        for word in ("held by flexctl serve", f"--socket {sock}"):
            if word not in c.stderr:
                return fail(f"message lacks '{word}': {c.stderr}")
        if os.path.exists(os.path.join(tmp, "local", "telemetry.csv")):
            return fail("the refused run wrote telemetry")
        print(c.stderr.strip())
        return 0
    finally:
        serve.terminate()
        serve.wait(timeout=60)


def main(argv):
    if len(argv) != 5:
        print(__doc__, file=sys.stderr)
        return 2
    flexctl, preload, cal, case = argv[1:]
    with tempfile.TemporaryDirectory() as tmp:
        if case == "metrics":
            return case_metrics(flexctl, preload, cal, tmp)
        if case == "read_eio":
            return case_fault(flexctl, preload, cal, tmp, FAKECOMEDI_INJECT="read:EIO:after=50")
        if case == "write_eio":
            return case_fault(flexctl, preload, cal, tmp, FAKECOMEDI_INJECT="write:EIO:after=50")
        if case == "rail":
            return case_fault(flexctl, preload, cal, tmp, FAKECOMEDI_AI="0=10.5")
        if case == "safe_outputs":
            return case_safe_outputs(flexctl, preload, cal, tmp)
        if case == "held_by_service":
            return case_held_by_service(flexctl, preload, cal, tmp)
        if case == "killed_serve":
            return case_killed_serve(flexctl, preload, cal, tmp)
        if case == "missing_device":
            return case_refused(flexctl, preload, cal, tmp, "/dev/comedi7",
                                "--set", "daq.device=/dev/comedi7")
        if case == "bad_channel":
            return case_refused(flexctl, preload, cal, tmp, "daq.theta_in.channel",
                                "--set", "daq.theta_in.channel=16")
    print(f"unknown case {case}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
