#!/usr/bin/env python3
"""The lab-PC workflow through the real `flexctl serve` on the sim backend, in real time.

usage: service_e2e.py FLEXCTL CASE

CASE is one of:
  workflow  serve; identify --socket writes a model into the state directory; run --socket
            --model latest --scheme MP runs and status --json shows its progress; setpoint 30
            moves theta toward 30 deg, visibly in the telemetry; stop ends it at 0 V; the run
            directory holds every file docs/outputs.md lists and metrics.json matches the CSV.
  hostile   nine hostile clients (holders, a byte a second, over-long floods, never reading)
            stay connected while stop is sent 50 times during runs: every stop ends its run
            within 1 s, at 0 V, and the service keeps serving.
  mistakes  a table of user mistakes through the real binary: each exits 2 with a message
            naming the problem, and none leaves a run directory behind.
Exit 0 when the case behaves as specified, 1 (with the reasons) when not.
"""
import json
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from run_e2e import HANG_GUARD_S, ZERO_MOTOR_V, ZERO_PZT_V, Failure, Telemetry, demand

# A plan the lab-rig sim estimates in about 18 s of real time: one repeat per MV, 4 s holds, and
# a 3 s model (the hold bounds the model length).
SHORT_PLAN = ["--set", "identification.hold_s=4", "--set", "identification.rest_s=0.5",
              "--set", "identification.repeats=1", "--set", "controller.model_length_s=3"]
# The tests share a noisy machine with the rest of the suite; SCHED_FIFO there would only make
# them compete with it.
BEST_EFFORT = ["--set", "loop.realtime=best_effort"]
# The bound on a stop under hostile clients: starvation would show as the 10 s idle
# timeout or never, so 1 s separates "got through" from "waited for a slot" by far.
STOP_BOUND_S = 1.0


class Service:
    """`flexctl serve` on the sim backend in a scratch state directory."""

    def __init__(self, flexctl, tmp, *more):
        self.flexctl = flexctl
        self.state = os.path.join(tmp, "state")
        os.makedirs(self.state)
        self.sock = os.path.join(tmp, "s.sock")
        self.env = dict(os.environ, FLEXCTL_RUNTIME_DIR=tmp)
        self.env.pop("FLEXCTL_SOCKET", None)
        self.log = open(os.path.join(tmp, "serve.log"), "w")
        self.proc = subprocess.Popen(
            [flexctl, "serve", "--backend", "sim", "--socket", self.sock, "--state-dir",
             self.state] + BEST_EFFORT + list(more),
            stdout=self.log, stderr=subprocess.STDOUT, env=self.env)
        end = time.monotonic() + HANG_GUARD_S
        while not os.path.exists(self.sock):
            demand(self.proc.poll() is None, f"serve exited {self.proc.returncode}: {self.logs()}")
            demand(time.monotonic() < end, "serve never created its socket")
            time.sleep(0.05)

    def logs(self):
        self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def cli(self, *args, timeout=HANG_GUARD_S):
        c = subprocess.run([self.flexctl] + list(args) + ["--socket", self.sock],
                           capture_output=True, text=True, timeout=timeout, env=self.env)
        return c.returncode, c.stdout, c.stderr

    def start_cli(self, *args):
        return subprocess.Popen([self.flexctl] + list(args) + ["--socket", self.sock],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=self.env)

    def status(self):
        rc, out, err = self.cli("status", "--json")
        demand(rc == 0, f"status exit {rc}: {err}")
        return json.loads(out)

    def ask(self, request):
        """One request on a fresh connection; the parsed answer."""
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(HANG_GUARD_S)
            s.connect(self.sock)
            s.sendall((json.dumps(request) + "\n").encode())
            buf = b""
            while not buf.endswith(b"\n"):
                chunk = s.recv(65536)
                demand(chunk, f"the service closed the connection before answering {request}")
                buf += chunk
        return json.loads(buf)

    def close(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=HANG_GUARD_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                raise Failure("serve did not end on SIGTERM")
        self.log.close()
        return self.proc.returncode


def wait_until(what, pred, proc=None):
    end = time.monotonic() + HANG_GUARD_S
    while True:
        v = pred()
        if v:
            return v
        demand(proc is None or proc.poll() is None, f"the client ended while waiting for {what}")
        demand(time.monotonic() < end, f"gave up waiting for {what}")
        time.sleep(0.1)


def finish(proc):
    try:
        out, err = proc.communicate(timeout=HANG_GUARD_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise Failure("a client hung")
    return proc.returncode, out, err


def check_at_rest(tel, where):
    last = tel.rows[-1]
    vm, vp = float(last["v_m_v"]), float(last["v_p_v"])
    demand(abs(vm) <= ZERO_MOTOR_V and abs(vp) <= ZERO_PZT_V,
           f"{where}: last row (sample {last['sample']}) is not at 0 V: v_m {vm} V, v_p {vp} V")


def check_gapless(tel, where):
    s = tel.samples()
    demand(s and s[0] == 0 and s == list(range(len(s))), f"{where}: sample column has a gap")
    demand(tel.dropped == 0, f"{where}: {tel.dropped} dropped records")


# ---- workflow ------------------------------------------------------------------------------


def model_checksum(path):
    with open(path) as f:
        m = re.search(r"^checksum: (\S+)$", f.read(), re.M)
    demand(m, f"{path} has no checksum line")
    return m.group(1).strip('"')


def check_metrics_against_csv(metrics, tel):
    """metrics.json's fields that the CSV determines, recomputed from the CSV."""
    demand(len(metrics["runs"]) == 1, f"metrics.json has {len(metrics['runs'])} runs")
    m = metrics["runs"][0]
    rows = tel.rows
    # The CSV prints 6 to 9 significant digits; the metrics are computed from the same samples
    # in double precision.
    tol = 1e-5

    def close(name, want):
        demand(abs(m[name] - want) <= tol * max(1.0, abs(want)),
               f"metrics.json {name} {m[name]} but the CSV gives {want}")

    close("motor_v_peak", max(abs(float(r["v_m_v"])) for r in rows))
    close("pzt_v_peak", max(abs(float(r["v_p_v"])) for r in rows))
    t_end = float(rows[-1]["t_s"])
    last_second = [float(r["theta_deg"]) for r in rows if float(r["t_s"]) >= t_end - 1.0 - 1e-9]
    close("theta_final_deg", sum(last_second) / len(last_second))
    law = {}
    for r in rows:
        law[r["dmc_status"]] = law.get(r["dmc_status"], 0) + 1
    for name, n in m["qp_status_counts"].items():
        demand(law.get(name, 0) == n,
               f"metrics.json counts {n} {name} samples, the CSV {law.get(name, 0)}")
    demand(m["faulted"] is False, "metrics.json says the run faulted")


def case_workflow(flexctl, tmp):
    svc = Service(flexctl, tmp, *SHORT_PLAN)
    try:
        # identify through the service: the model lands in the state directory.
        rc, out, err = svc.cli("identify", "--json")
        demand(rc == 0, f"identify --socket exit {rc}: {err}")
        ident = json.loads(out)["identify"]
        model = ident["model_path"]
        demand(model and os.path.dirname(model) == os.path.join(svc.state, "models"),
               f"identify's model_path {model} is not in the state directory's models/")
        demand(os.path.isfile(model), f"{model} does not exist")
        for f in ("telemetry.csv", "run.json", "config.yaml", "model.yaml"):
            demand(os.path.isfile(os.path.join(ident["run_dir"], f)),
                   f"the identification's run directory has no {f}")

        # run the identified model until stopped, following the job like a user would.
        run = svc.start_cli("run", "--scheme", "MP", "--model", "latest", "--json")
        first = wait_until("the run's progress",
                           lambda: (lambda s: s if s["state"] == "running" and
                                    s["job"]["progress"]["sample"] > 50 else None)(svc.status()),
                           run)
        job = first["job"]
        demand(job["model"] == model, f"the run uses {job['model']}, not the latest {model}")
        p = first["job"]["progress"]
        for key in ("sample", "elapsed_s", "remaining_s", "theta_deg", "vibration_v",
                    "supervisor", "setpoint_deg"):
            demand(key in p, f"status progress lacks {key}: {p}")
        demand(p["remaining_s"] is None, "a run until stopped reports remaining_s")
        demand(p["setpoint_deg"] == 45, f"progress setpoint {p['setpoint_deg']}, not 45")
        # theta close to 45 deg before the change, so that the move toward 30 is the change's.
        wait_until("theta near 45 deg",
                   lambda: svc.status()["job"]["progress"]["theta_deg"] > 40.0, run)
        later = svc.status()["job"]["progress"]
        demand(later["sample"] > p["sample"] and later["elapsed_s"] > p["elapsed_s"],
               "progress does not advance")

        rc, out, err = svc.cli("setpoint", "30")
        demand(rc == 0, f"setpoint exit {rc}: {err}")
        wait_until("theta near 30 deg",
                   lambda: abs(svc.status()["job"]["progress"]["theta_deg"] - 30.0) < 1.0, run)

        rc, out, err = svc.cli("stop")
        demand(rc == 0, f"stop exit {rc}: {err}")
        rc, out, err = finish(run)
        demand(rc == 0, f"run --socket exit {rc}: {err}")
        report = json.loads(out)
        run_dir = report["run_dir"]
        demand(os.path.dirname(run_dir) == os.path.join(svc.state, "runs"),
               f"run_dir {run_dir} is not under the state directory's runs/")
        demand(report["exit"] == "stop_requested" and report["outputs_zeroed"],
               f"run ended {report['exit']}, outputs_zeroed {report['outputs_zeroed']}")

        # the run directory: every file, and what they say agrees.
        for f in ("telemetry.csv", "metrics.json", "config.yaml", "run.json"):
            demand(os.path.isfile(os.path.join(run_dir, f)), f"{run_dir} has no {f}")
        demand(not os.path.exists(os.path.join(run_dir, "fault_report.txt")),
               "a clean run left a fault report")
        tel = Telemetry(os.path.join(run_dir, "telemetry.csv"))
        check_gapless(tel, "telemetry")
        check_at_rest(tel, "telemetry")
        demand(len(tel.rows) == report["loop"]["cycles"],
               f"{len(tel.rows)} rows for {report['loop']['cycles']} cycles")
        sp = [float(r["setpoint_deg"]) for r in tel.rows if r["setpoint_deg"] != "nan"]
        change = next((i for i, v in enumerate(sp) if v == 30.0), None)
        demand(sp[0] == 45.0 and change is not None and all(v == 30.0 for v in sp[change:]),
               "the telemetry's setpoint column does not go from 45 to 30 once")
        theta = [float(r["theta_deg"]) for r in tel.rows]
        # Moved toward 30 deg: at the stop (taken when the status read within 1 deg of it) at
        # least 80 % of the way from where the change found it, in the recorded truth.
        demand(theta[change] > 40.0 and
               abs(theta[-1] - 30.0) < 0.2 * abs(theta[change] - 30.0),
               f"theta {theta[change]:.2f} deg at the change, {theta[-1]:.2f} deg at the end")
        with open(os.path.join(run_dir, "metrics.json")) as f:
            check_metrics_against_csv(json.load(f), tel)
        with open(os.path.join(run_dir, "run.json")) as f:
            manifest = json.load(f)
        demand(manifest["model"] == model, f"run.json names model {manifest['model']}")
        demand(manifest["model_checksum"] == model_checksum(model),
               f"run.json checksum {manifest['model_checksum']} is not the model file's")
        demand(re.fullmatch(r"[0-9a-f]{12}(-dirty)?|unknown", manifest["git_revision"]),
               f"run.json git_revision {manifest['git_revision']!r}")
        demand(manifest["setpoint_changes"] and manifest["setpoint_changes"][0]["setpoint_deg"]
               == 30, f"run.json setpoint_changes {manifest['setpoint_changes']}")
        with open(os.path.join(run_dir, "config.yaml")) as f:
            demand("model_length_s: 3" in f.read(), "config.yaml is not the service's config")

        after = svc.status()
        demand(after["state"] == "idle" and after["last_run"]["exit"] == "stop_requested",
               f"after stop the service is {after['state']}, last run {after['last_run']['exit']}")
        print(f"identified {model}; ran {len(tel.rows)} samples; setpoint 45 -> 30 at sample "
              f"{tel.rows[change]['sample']}; final theta {theta[-1]:.2f} deg; 0 V at the end")
    finally:
        rc = svc.close()
    demand(rc == 0, f"serve exited {rc} on SIGTERM")
    return 0


# ---- hostile clients ------------------------------------------------------------------------


class Hostile(threading.Thread):
    """A client that misbehaves in one way until told to stop, reconnecting when dropped."""

    def __init__(self, sock, kind, done):
        super().__init__(daemon=True)
        self.sock, self.kind, self.done = sock, kind, done
        self.connections = 0

    def run(self):
        while not self.done.is_set():
            try:
                with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                    s.connect(self.sock)
                    self.connections += 1
                    getattr(self, self.kind)(s)
            except OSError:
                pass  # dropped by the service, as it should be: come back
            self.done.wait(0.05)

    def hold(self, s):
        s.settimeout(0.5)
        while not self.done.is_set():
            try:
                if not s.recv(1):
                    return
            except socket.timeout:
                pass

    def trickle(self, s):
        for b in b'{"cmd":"status"}\n' * 100:
            if self.done.wait(1.0):
                return
            s.send(bytes([b]))

    def flood(self, s):
        s.setblocking(False)
        line = b"x" * 8192
        while not self.done.is_set():
            try:
                s.send(line)
            except BlockingIOError:
                self.done.wait(0.01)

    def deaf(self, s):
        s.setblocking(False)
        req = b'{"cmd":"status","text":true}\n' * 64
        while not self.done.is_set():
            try:
                s.send(req)
            except BlockingIOError:
                self.done.wait(0.01)


def case_hostile(flexctl, tmp):
    svc = Service(flexctl, tmp)
    done = threading.Event()
    kinds = ["hold"] * 3 + ["trickle"] * 2 + ["flood"] * 2 + ["deaf"] * 2
    clients = [Hostile(svc.sock, k, done) for k in kinds]
    delays = []
    try:
        for c in clients:
            c.start()
        time.sleep(1.0)
        for i in range(50):
            started = None
            for _ in range(100):
                try:
                    a = svc.ask({"cmd": "run", "scheme": "MP", "duration_s": 0})
                except (OSError, json.JSONDecodeError, Failure):
                    continue  # evicted by a hostile newcomer before the answer: ask again
                if a.get("ok"):
                    started = a["job"]
                    break
                demand(a["error"]["code"] == "busy", f"run refused: {a}")
                time.sleep(0.05)
            demand(started is not None, f"stop {i}: the run never started")
            time.sleep(0.2 + 0.01 * (i % 10))  # stop at different points of the loop's period
            t0 = time.monotonic()
            rc, out, err = svc.cli("stop")
            delays.append(time.monotonic() - t0)
            demand(rc == 0, f"stop {i} exit {rc}: {err}")
            demand(delays[-1] <= STOP_BOUND_S,
                   f"stop {i} took {delays[-1]:.3f} s to end the run (bound {STOP_BOUND_S} s)")
            tel = Telemetry(os.path.join(started["run_dir"], "telemetry.csv"))
            check_gapless(tel, f"run {i}")
            check_at_rest(tel, f"run {i}")
        done.set()
        for c in clients:
            c.join(timeout=5)
        demand(all(c.connections >= 1 for c in clients), "a hostile client never connected")
        demand(svc.status()["state"] == "idle", "the service is not idle after the stops")
        reconnects = sum(c.connections for c in clients)
        print(f"50 stops under {len(clients)} hostile clients ({reconnects} connections): "
              f"median {statistics.median(delays) * 1e3:.0f} ms, max {max(delays) * 1e3:.0f} ms "
              f"from the stop command to the run ended at 0 V")
    finally:
        done.set()
        rc = svc.close()
    demand(rc == 0, f"serve exited {rc} on SIGTERM")
    return 0


# ---- user mistakes --------------------------------------------------------------------------


def case_mistakes(flexctl, tmp):
    long_sock = "/tmp/" + "a" * 120 + "/s.sock"
    afile = os.path.join(tmp, "afile")
    open(afile, "w").write("not a model\n")
    full = os.path.join(tmp, "full")
    os.makedirs(full)
    open(os.path.join(full, "telemetry.csv"), "w").write("old data\n")
    nowhere = os.path.join(tmp, "nowhere", "x")
    svc = Service(flexctl, os.path.join(tmp, "svc"))
    sock = svc.sock
    busy = None
    # (what, arguments, words the message must contain); local runs use the sim in stepped time
    # or are refused before their first sample.
    table = [
        ("socket path too long", ["status", "--socket", long_sock], ["too long"]),
        ("no service on the socket", ["status", "--socket", nowhere], ["no flexctl serve"]),
        ("stop with no service", ["stop", "--socket", nowhere], ["no flexctl serve"]),
        ("setpoint with no service", ["setpoint", "10", "--socket", nowhere],
         ["no flexctl serve"]),
        ("second serve", ["serve", "--backend", "sim", "--socket", sock, "--state-dir",
                          os.path.join(tmp, "other")], ["another flexctl serve", "--socket"]),
        ("serve without a state directory", ["serve", "--socket", os.path.join(tmp, "x.sock")],
         ["state directory"]),
        ("serve state directory is a file", ["serve", "--socket", os.path.join(tmp, "y.sock"),
                                             "--state-dir", afile], ["--state-dir", "a file"]),
        ("run --out is a file", ["run", "--duration", "1", "--out", afile], ["--out", "a file"]),
        ("run --out not empty", ["run", "--duration", "1", "--out", full],
         ["not empty", "--overwrite"]),
        ("identify --out is a directory", ["identify", "--out", full], ["is a directory"]),
        ("identify --out parent missing", ["identify", "--out", nowhere], ["does not exist"]),
        ("identify --plot parent missing", ["identify", "--plot", nowhere], ["does not exist"]),
        ("identify --plot is a file", ["identify", "--plot", afile], ["a file"]),
        ("simulate --out is a file", ["simulate", "--out", afile], ["--out", "a file"]),
        ("missing model file", ["run", "--duration", "1", "--model", nowhere], [nowhere]),
        ("not a model file", ["run", "--duration", "1", "--model", afile], [afile]),
        ("unknown scheme", ["run", "--scheme", "XX"], ["--scheme", "XX"]),
        ("unknown config key", ["run", "--set", "controller.nonsense=1"],
         ["controller.nonsense"]),
        ("bad config value", ["run", "--set", "loop.period_ms=abc"], ["loop.period_ms"]),
        ("missing config file", ["run", "--config", nowhere], [nowhere]),
        ("unknown preset", ["run", "--preset", "nope"], ["nope"]),
        ("setpoint beyond the limit", ["run", "--duration", "1", "--setpoint", "1000"],
         ["--setpoint", "theta_limit_deg"]),
        ("plan shorter than the model", ["identify", "--set", "identification.hold_s=1"],
         ["model_length_s", "hold_s"]),
        ("config options with --socket", ["run", "--socket", sock, "--preset", "lab-rig"],
         ["--socket", "flexctl serve"]),
        ("setpoint with no job", ["setpoint", "30", "--socket", sock], ["no run is active"]),
        ("setpoint not a number", ["setpoint", "abc", "--socket", sock], ["abc"]),
        ("latest with no model", ["run", "--socket", sock, "--model", "latest"],
         ["no model", "latest"]),
        ("served model missing", ["run", "--socket", sock, "--model", "nope.yaml"],
         ["nope.yaml"]),
        ("served setpoint beyond the limit",
         ["run", "--socket", sock, "--setpoint", "1000", "--duration", "1"], ["theta_limit_deg"]),
        ("unknown subcommand", ["frobnicate"], ["frobnicate"]),
        ("unknown log level", ["--log-level", "nope", "daq-info"], ["--log-level", "nope"]),
    ]
    failures = []
    try:
        for what, args, words in table:
            env = dict(os.environ, FLEXCTL_RUNTIME_DIR=tmp)
            env.pop("STATE_DIRECTORY", None)
            env.pop("FLEXCTL_SOCKET", None)
            c = subprocess.run([flexctl] + args, capture_output=True, text=True, cwd=tmp,
                               timeout=HANG_GUARD_S, env=env)
            msg = (c.stderr + c.stdout).strip()
            problems = []
            if c.returncode != 2:
                problems.append(f"exit {c.returncode}")
            if "internal error" in msg.lower() or "filesystem error" in msg or "Broken pipe" in msg:
                problems.append("an internal or raw system error")
            missing = [w for w in words if w.lower() not in msg.lower()]
            if missing:
                problems.append(f"message lacks {missing}")
            line = msg.splitlines()[0] if msg else "<no message>"
            print(f"{'FAIL' if problems else 'ok  '} {what}: {line[:160]}")
            if problems:
                failures.append(f"{what}: {', '.join(problems)}: {msg}")
        # A run held by a busy service is refused as well, naming the job.
        busy = svc.start_cli("run", "--scheme", "MP", "--duration", "30")
        wait_until("the busy run", lambda: svc.status()["state"] == "running", busy)
        rc, out, err = svc.cli("run", "--scheme", "NC", "--duration", "1")
        print(f"{'ok  ' if rc == 2 else 'FAIL'} second run while busy: {err.strip()[:160]}")
        if rc != 2 or "busy" not in err and "active" not in err:
            failures.append(f"second run while busy: exit {rc}: {err}")
        svc.cli("stop")
        finish(busy)
        demand(not os.path.exists(os.path.join(tmp, "flexctl-runs")),
               "a refused local command left a run directory behind")
    finally:
        if busy is not None and busy.poll() is None:
            busy.kill()
        svc.close()
    demand(not failures, f"{len(failures)} of {len(table) + 1} mistakes misreported:\n" +
           "\n".join(failures))
    print(f"{len(table) + 1} user mistakes, each exit 2 with a message naming it")
    return 0


CASES = {"workflow": case_workflow, "hostile": case_hostile, "mistakes": case_mistakes}


def main(argv):
    if len(argv) != 3 or argv[2] not in CASES:
        print(__doc__, file=sys.stderr)
        return 2
    flexctl = os.path.abspath(argv[1])
    # Short: socket paths must stay under 108 bytes.
    with tempfile.TemporaryDirectory(prefix="fx-", dir="/tmp") as tmp:
        try:
            return CASES[argv[2]](flexctl, tmp)
        except Failure as e:
            print(f"FAIL: {e}")
            return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
