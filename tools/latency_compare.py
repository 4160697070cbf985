#!/usr/bin/env python3
"""Wake-latency comparison: `flexctl run --backend sim --scheme MP` and cyclictest at the same
time, on two different CPUs at the same period and SCHED_FIFO priority, then again with the CPUs
swapped (so that a CPU that is worse than the other, e.g. the one taking the interrupts, counts
against both programs once).

usage: latency_compare.py [--flexctl build/daemon/flexctl] [--seconds 60] [--period-ms 10]
                          [--priority 80] [--cpus A,B] [--load] [--json]

--load runs stress-ng beside them for the whole measurement, at normal (non-real-time)
priority: a CPU hog on every CPU, and file-system and sync I/O on the disk of the temporary
directory. Both programs lock their memory and hold /dev/cpu_dma_latency at 0.

Each round reports both programs' p50 / p99 / max wake latency [us] and the ratio of the p99s;
the result is the geometric mean of the two rounds' ratios (a CPU's own bias cancels out). The
target (issue 20): ratio <= 1.2, no overrun and no dropped telemetry record in either flexctl
run. Both latencies are counted alike: cyclictest's histogram has 1 us bins holding the
truncated latency, and flexctl's wake_late_us of every sample (its telemetry CSV) is truncated
the same way.

Needs root (or CAP_SYS_NICE, CAP_IPC_LOCK and a memlock limit), rt-tests' cyclictest and, for
--load, stress-ng (tools/install-deps installs both). Exits 0 when the target is met, 1 when it
is not, 2 on a setup error (missing tool, fewer than two CPUs, a program that failed).
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

TARGET_RATIO = 1.2


def percentile_from_hist(hist, q):
    """The q-quantile of a histogram {whole us: count}, as cyclictest bins it."""
    total = sum(hist.values())
    if total == 0:
        return float("nan")
    acc = 0
    for us in sorted(hist):
        acc += hist[us]
        if acc >= q * total:
            return float(us)
    return float(max(hist))


def summary(hist, maximum):
    return {"p50": percentile_from_hist(hist, 0.5), "p99": percentile_from_hist(hist, 0.99),
            "max": maximum, "samples": sum(hist.values())}


def cyclictest_command(seconds, period_ms, priority, cpu, histfile):
    exe = shutil.which("cyclictest")
    if exe is None:
        raise RuntimeError("cyclictest not found (apt-get install rt-tests)")
    interval_us = int(round(period_ms * 1000))
    loops = int(round(seconds * 1000 / period_ms))
    return [exe, "--mlockall", f"--priority={priority}", f"--interval={interval_us}",
            f"--loops={loops}", "--quiet", "--histogram=100000", f"--histfile={histfile}",
            f"--affinity={cpu}"]


def read_cyclictest(histfile):
    hist, maximum = {}, float("nan")
    with open(histfile) as f:
        for line in f:
            if line.startswith("# Max Latencies:"):
                maximum = float(line.split(":")[1].split()[0])
            if line.startswith("#") or not line.strip():
                continue
            parts = line.split()
            count = int(parts[1])
            if count:
                hist[int(parts[0])] = count
    return summary(hist, maximum)


def flexctl_command(flexctl, seconds, period_ms, priority, cpu, out_dir):
    return [flexctl, "run", "--backend", "sim", "--scheme", "MP", "--duration", str(seconds),
            "--json", "--out", out_dir, "--set", f"loop.period_ms={period_ms}",
            "--set", f"loop.priority={priority}", "--set", f"loop.cpu={cpu}",
            "--set", "loop.realtime=enforce", "--log-level", "warn"]


def read_flexctl(stdout, out_dir):
    loop = json.loads(stdout)["loop"]
    hist, maximum, samples, gaps = {}, 0.0, [], 0
    with open(os.path.join(out_dir, "telemetry.csv")) as f:
        rows = csv.DictReader(line for line in f if not line.startswith("#"))
        for row in rows:
            late = max(0.0, float(row["wake_late_us"]))
            hist[int(late)] = hist.get(int(late), 0) + 1
            maximum = max(maximum, late)
            samples.append(int(row["sample"]))
    gaps = sum(1 for a, b in zip(samples, samples[1:]) if b != a + 1)
    s = summary(hist, maximum)
    s.update({"overruns": loop["overruns"], "dropped": loop["telemetry_dropped"],
              "sample_gaps": gaps, "cycles": loop["cycles"],
              "helpers_off_cpu": loop.get("helpers_off_cpu"), "sched_fifo": loop["sched_fifo"]})
    return s


def stress_command(tmp):
    exe = shutil.which("stress-ng")
    if exe is None:
        raise RuntimeError("stress-ng not found (apt-get install stress-ng)")
    ncpu = os.cpu_count() or 1
    # Runs until killed; --temp-path puts the disk load where the temporary files are.
    return [exe, "--cpu", str(ncpu), "--hdd", "1", "--hdd-bytes", "256M", "--io", "1",
            "--temp-path", tmp, "--quiet", "--timeout", "0"]


def run_round(a, flexctl_cpu, cyclictest_cpu, tmp):
    histfile = os.path.join(tmp, f"hist-{flexctl_cpu}.txt")
    out_dir = os.path.join(tmp, f"run-{flexctl_cpu}")
    cyc = subprocess.Popen(
        cyclictest_command(a.seconds, a.period_ms, a.priority, cyclictest_cpu, histfile),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    flx = subprocess.Popen(
        flexctl_command(a.flexctl, a.seconds, a.period_ms, a.priority, flexctl_cpu, out_dir),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    flx_out, flx_err = flx.communicate()
    _, cyc_err = cyc.communicate()
    if flx.returncode != 0:
        raise RuntimeError(f"flexctl run exited {flx.returncode}: {flx_err.strip()}")
    if cyc.returncode != 0:
        raise RuntimeError(f"cyclictest exited {cyc.returncode}: {cyc_err.strip()}")
    f = read_flexctl(flx_out, out_dir)
    c = read_cyclictest(histfile)
    ratio = f["p99"] / c["p99"] if c["p99"] > 0 else float("nan")
    return {"flexctl_cpu": flexctl_cpu, "cyclictest_cpu": cyclictest_cpu, "flexctl_us": f,
            "cyclictest_us": c, "p99_ratio": ratio}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flexctl", default=os.path.join(os.path.dirname(__file__), "..", "build",
                                                      "daemon", "flexctl"))
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--period-ms", type=float, default=10.0)
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--cpus", default="", help="two CPUs A,B (default: the first two allowed)")
    ap.add_argument("--load", action="store_true", help="stress-ng on every CPU and the disk")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    try:
        if a.cpus:
            cpus = [int(c) for c in a.cpus.split(",")]
            if len(cpus) != 2 or cpus[0] == cpus[1]:
                raise ValueError(f"--cpus takes two different CPUs A,B, not '{a.cpus}'")
        else:
            allowed = sorted(os.sched_getaffinity(0))
            if len(allowed) < 2:
                raise RuntimeError("two CPUs are needed (one each); this process may use "
                                   f"{allowed}")
            cpus = allowed[:2]
        with tempfile.TemporaryDirectory(prefix="latency_compare-") as tmp:
            stress = None
            if a.load:
                stress = subprocess.Popen(stress_command(tmp), stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL)
            try:
                rounds = [run_round(a, cpus[0], cpus[1], tmp), run_round(a, cpus[1], cpus[0], tmp)]
            finally:
                if stress is not None:
                    stress.terminate()
                    stress.wait()
    except (RuntimeError, subprocess.SubprocessError, OSError, KeyError, ValueError) as e:
        print(f"latency_compare: {e}", file=sys.stderr)
        return 2
    ratios = [r["p99_ratio"] for r in rounds]
    ratio = math.sqrt(ratios[0] * ratios[1]) if all(r > 0 for r in ratios) else float("nan")
    clean = all(r["flexctl_us"]["overruns"] == 0 and r["flexctl_us"]["dropped"] == 0 and
                r["flexctl_us"]["sample_gaps"] == 0 for r in rounds)
    ok = clean and ratio <= TARGET_RATIO
    result = {"period_ms": a.period_ms, "priority": a.priority, "seconds": a.seconds,
              "load": a.load, "rounds": rounds, "p99_ratio": ratio,
              "target_ratio": TARGET_RATIO, "target_met": ok}
    if a.json:
        print(json.dumps(result))
        return 0 if ok else 1
    print(f"period {a.period_ms} ms, SCHED_FIFO {a.priority}, {a.seconds:g} s per round, "
          f"{'stress-ng on every CPU and the disk' if a.load else 'no load'}")
    print("round  program     cpu      p50      p99      max  overruns  dropped")
    for i, r in enumerate(rounds, 1):
        f, c = r["flexctl_us"], r["cyclictest_us"]
        print(f"{i:5}  flexctl     {r['flexctl_cpu']:3}  {f['p50']:7.0f}  {f['p99']:7.0f}  "
              f"{f['max']:7.1f}  {f['overruns']:8}  {f['dropped']:7}")
        print(f"{i:5}  cyclictest  {r['cyclictest_cpu']:3}  {c['p50']:7.0f}  {c['p99']:7.0f}  "
              f"{c['max']:7.1f}")
        print(f"       p99 ratio {r['p99_ratio']:.2f}")
    print(f"p99 ratio, CPUs swapped (geometric mean): {ratio:.2f}; target <= {TARGET_RATIO} "
          f"with no overrun and no dropped record: {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
