#!/usr/bin/python3
"""What the live view costs the real-time loop: wake-latency p99 of served MP runs with and
without a viewer, back to back on the same serve, in alternating pairs (issue 19's target: with
a browser connected the p99 stays within 1.1x of the run without one).

usage: web_loop_cost.py [--flexctl build/daemon/flexctl] [--seconds 10] [--pairs 3]
                        [--viewer browser|sse] [--json]

browser: the page in headless Chromium (what a lab has open); sse: a plain reader of
/api/events at the page's rate. Prints each run's p50/p99 and the ratio of the medians of the
p99s; exits 0 when the ratio is <= 1.1, 1 when not, 2 on a setup error. Run it on an idle
machine as root (SCHED_FIFO); the comparison is fair on any kernel since both sides share it.
"""
import argparse
import json
import os
import socket
import statistics
import sys
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "web"))
import web_test  # noqa: E402  (serve + web on a free port, the page's control calls)

TARGET_RATIO = 1.1


def run_once(rig, seconds):
    code, data = rig.control("/api/run", {"scheme": "MP", "setpoint_deg": 30,
                                          "duration_s": seconds})
    if code != 200:
        raise RuntimeError("run refused: %s" % data[:200])
    job = json.loads(data)["job"]["id"]
    last = web_test.wait_for(lambda: (rig.status().get("last_run") or {}).get("id") == job
                             and rig.status()["last_run"], "the run's end", seconds + 30)
    lat = last["loop"]["wake_latency_us"]
    return {"p50_us": lat["p50"], "p99_us": lat["p99"], "overruns": last["loop"]["overruns"]}


class SseViewer:
    def __init__(self, port):
        self.sock = web_test.sse_reader(port)
        self.stop = False
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        while not self.stop:
            try:
                if not self.sock.recv(65536):
                    return
            except OSError:
                return

    def close(self):
        self.stop = True
        self.sock.close()


class BrowserViewer:
    def __init__(self, port):
        self.driver = web_test.headless_chromium()
        self.driver.get("http://127.0.0.1:%d/" % port)
        web_test.wait_for(lambda: self.driver.execute_script("return window.flexctl.limits"),
                          "the page's stream")

    def close(self):
        self.driver.quit()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--flexctl", default="build/daemon/flexctl")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--viewer", choices=["browser", "sse"], default="browser")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if not os.access(a.flexctl, os.X_OK):
        print("web_loop_cost: no flexctl binary at %s" % a.flexctl, file=sys.stderr)
        return 2
    rig = web_test.Rig(a.flexctl)
    runs = {"without": [], "with": []}
    try:
        for _ in range(a.pairs):
            runs["without"].append(run_once(rig, a.seconds))
            viewer = BrowserViewer(rig.port) if a.viewer == "browser" else SseViewer(rig.port)
            try:
                runs["with"].append(run_once(rig, a.seconds))
            finally:
                viewer.close()
    finally:
        rig.close()
    med = {k: statistics.median(r["p99_us"] for r in v) for k, v in runs.items()}
    ratio = med["with"] / med["without"] if med["without"] > 0 else float("inf")
    result = {"viewer": a.viewer, "seconds": a.seconds, "pairs": a.pairs, "runs": runs,
              "median_p99_us": med, "ratio": ratio, "target": TARGET_RATIO}
    if a.json:
        print(json.dumps(result, indent=1))
    else:
        for k in ("without", "with"):
            for r in runs[k]:
                print("%-7s viewer: wake p50 %7.1f us  p99 %7.1f us  overruns %d"
                      % (k, r["p50_us"], r["p99_us"], r["overruns"]))
        print("median p99: without %.1f us, with %.1f us; ratio %.3f (target <= %.1f)"
              % (med["without"], med["with"], ratio, TARGET_RATIO))
    return 0 if ratio <= TARGET_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
