#!/usr/bin/env python3
"""Wake-latency comparison: cyclictest and `flexctl run --backend sim`, back to back, at the same
period and SCHED_FIFO priority (issue 7's target: flexctl p99 <= 1.2 x cyclictest p99 + 10 us,
and no overrun at 10 ms).

usage: latency_compare.py [--flexctl build/daemon/flexctl] [--seconds 60] [--period-ms 10]
                          [--priority 80] [--cpu -1] [--json]

Needs root (or CAP_SYS_NICE and a memlock limit) and rt-tests' cyclictest. Prints both p50 / p99
/ max wake latencies and the ratio; exits 0 when the target is met, 1 when it is not, 2 on a
setup error. Run it on an idle machine: both measure the same kernel, so the comparison is fair
even where the absolute numbers (a VM, no PREEMPT_RT) are poor.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile


def percentile_from_hist(hist, q):
    total = sum(hist.values())
    if total == 0:
        return float("nan")
    acc = 0
    for us in sorted(hist):
        acc += hist[us]
        if acc >= q * total:
            return float(us)
    return float(max(hist))


def run_cyclictest(seconds, period_ms, priority, cpu):
    exe = shutil.which("cyclictest")
    if exe is None:
        raise RuntimeError("cyclictest not found (apt-get install rt-tests)")
    interval_us = int(round(period_ms * 1000))
    loops = int(seconds * 1000 / period_ms)
    with tempfile.TemporaryDirectory() as d:
        histfile = os.path.join(d, "hist.txt")
        cmd = [exe, "--mlockall", f"--priority={priority}", f"--interval={interval_us}",
               f"--loops={loops}", "--quiet", "--histogram=100000", f"--histfile={histfile}"]
        if cpu >= 0:
            cmd.append(f"--affinity={cpu}")
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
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
    return {"p50": percentile_from_hist(hist, 0.5), "p99": percentile_from_hist(hist, 0.99),
            "max": maximum}


def run_flexctl(flexctl, seconds, period_ms, priority, cpu):
    cmd = [flexctl, "run", "--backend", "sim", "--scheme", "MP", "--duration", str(seconds),
           "--json", "--set", f"loop.period_ms={period_ms}", "--set", f"loop.priority={priority}",
           "--set", f"loop.cpu={cpu}", "--set", "loop.realtime=enforce", "--log-level", "warn"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    loop = json.loads(out)["loop"]
    return {"p50": loop["wake_latency_us"]["p50"], "p99": loop["wake_latency_us"]["p99"],
            "max": loop["wake_latency_us"]["max"], "overruns": loop["overruns"],
            "cycles": loop["cycles"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flexctl", default=os.path.join(os.path.dirname(__file__), "..", "build",
                                                      "daemon", "flexctl"))
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--period-ms", type=float, default=10.0)
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--cpu", type=int, default=-1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    try:
        cyc = run_cyclictest(a.seconds, a.period_ms, a.priority, a.cpu)
        flx = run_flexctl(a.flexctl, a.seconds, a.period_ms, a.priority, a.cpu)
    except (RuntimeError, subprocess.CalledProcessError, OSError, KeyError, ValueError) as e:
        print(f"latency_compare: {e}", file=sys.stderr)
        return 2
    bound = 1.2 * cyc["p99"] + 10.0
    ok = flx["p99"] <= bound and flx["overruns"] == 0
    result = {"cyclictest_us": cyc, "flexctl_us": flx, "p99_ratio": flx["p99"] / cyc["p99"]
              if cyc["p99"] > 0 else None, "p99_bound_us": bound, "target_met": ok}
    if a.json:
        print(json.dumps(result))
    else:
        print(f"period {a.period_ms} ms, priority {a.priority}, {a.seconds} s each")
        print(f"cyclictest  p50 {cyc['p50']:7.1f}  p99 {cyc['p99']:7.1f}  max {cyc['max']:7.1f} us")
        print(f"flexctl     p50 {flx['p50']:7.1f}  p99 {flx['p99']:7.1f}  max {flx['max']:7.1f} us"
              f"  overruns {flx['overruns']} of {flx['cycles']}")
        print(f"target p99 <= 1.2 x {cyc['p99']:.1f} + 10 = {bound:.1f} us: "
              f"{'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
