#!/usr/bin/python3
"""flexctl web through the real binaries: `serve` on the simulated rig and `web` in front of it.

    web_test.py FLEXCTL http      the HTTP checks (Host, header, token, size, rate, streams)
    web_test.py FLEXCTL browser   headless Chromium through Selenium (python3-selenium)
    web_test.py FLEXCTL browser --screenshot PNG

Every timeout below is a hang guard for a broken build, not a timing assertion.
"""
import contextlib
import csv
import http.client
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

HANG_GUARD_S = 30.0


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred, what, guard=HANG_GUARD_S):
    end = time.monotonic() + guard
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.2)  # a few requests a second: well under the bridge's rate limit
    raise AssertionError("timed out waiting for " + what)


class Rig:
    """serve (sim, best-effort real time) and web on a free loopback port, in a temp dir."""

    def __init__(self, flexctl):
        self.dir = tempfile.mkdtemp(prefix="flexctl-web-test-")
        self.sock = os.path.join(self.dir, "flexctl.sock")
        self.port = free_port()
        env = dict(os.environ, FLEXCTL_RUNTIME_DIR=self.dir)
        self.logs = []
        self.serve = self._start([flexctl, "serve", "--backend", "sim", "--socket", self.sock,
                                  "--state-dir", os.path.join(self.dir, "state"),
                                  "--set", "loop.realtime=best_effort"], env, "serve.log")
        wait_for(lambda: os.path.exists(self.sock), "the service's socket")
        self.web = self._start([flexctl, "web", "--socket", self.sock,
                                "--runs-dir", os.path.join(self.dir, "state", "runs"),
                                "--listen", "127.0.0.1:%d" % self.port], env, "web.log")
        self.token_file = os.path.join(self.dir, "web.token")
        wait_for(lambda: self._up(), "flexctl web")
        self.token = open(self.token_file).read().strip()

    def _start(self, argv, env, log):
        f = open(os.path.join(self.dir, log), "wb")
        self.logs.append(f)
        return subprocess.Popen(argv, env=env, stdout=f, stderr=subprocess.STDOUT)

    def _up(self):
        try:
            return self.request("GET", "/")[0] == 200
        except OSError:
            return False

    def request(self, method, path, body=None, headers=None, host=None):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        h = {"Host": host or "127.0.0.1:%d" % self.port}
        h.update(headers or {})
        c.request(method, path, body=body, headers=h)
        r = c.getresponse()
        data = r.read()
        c.close()
        return r.status, data

    def control(self, path, body=None, token=True):
        h = {"X-Flexctl": "1", "Content-Type": "application/json"}
        if token:
            h["Authorization"] = "Bearer " + self.token
        return self.request("POST", path, json.dumps(body or {}), h)

    def status(self):
        code, data = self.request("GET", "/api/status")
        assert code == 200, (code, data)
        return json.loads(data)

    def close(self):
        for p in (self.web, self.serve):
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        for f in self.logs:
            f.close()

    def log(self, name):
        with open(os.path.join(self.dir, name), errors="replace") as f:
            return f.read()


def expect(cond, what):
    if not cond:
        raise AssertionError(what)
    print("ok  " + what)


def sse_reader(port, read=True):
    """An event stream; returns the socket after the response head."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall(("GET /api/events HTTP/1.1\r\nHost: 127.0.0.1:%d\r\n\r\n" % port).encode())
    return s


def read_events(s, n):
    buf = b""
    events = []
    while len(events) < n:
        chunk = s.recv(65536)
        if not chunk:
            break
        buf += chunk
        while b"\n\n" in buf:
            msg, buf = buf.split(b"\n\n", 1)
            for line in msg.split(b"\n"):
                if line.startswith(b"data: {\"event\""):
                    events.append(json.loads(line[6:]))
    return events


def http_checks(rig):
    idle = rig.status()
    expect(idle["state"] == "idle", "the service is idle")
    code, _ = rig.request("GET", "/", host="evil.example:%d" % rig.port)
    expect(code == 421, "a wrong Host is refused with 421 (got %d)" % code)
    code, _ = rig.request("POST", "/api/stop", "{}", {"X-Flexctl": "1"}, host="evil.example")
    expect(code == 421, "a wrong Host cannot even stop (421)")
    code, _ = rig.request("POST", "/api/run", json.dumps({"scheme": "MP"}),
                          {"Authorization": "Bearer " + rig.token})
    expect(code == 403, "a control without the X-Flexctl header is refused with 403")
    code, _ = rig.control("/api/run", {"scheme": "MP"}, token=False)
    expect(code == 403, "a control without the token is refused with 403")
    code, _ = rig.request("POST", "/api/run", "{}", {"X-Flexctl": "1",
                                                     "Authorization": "Bearer " + "0" * 64})
    expect(code == 403, "a control with a wrong token is refused with 403")
    code, _ = rig.request("POST", "/api/run", json.dumps({"scheme": "MP"}),
                          {"X-Flexctl": "1", "Authorization": "Bearer " + rig.token,
                           "Origin": "http://evil.example"})
    expect(code == 403, "a control from a foreign Origin is refused with 403")
    code, _ = rig.control("/api/run", {"scheme": "MP", "pad": "x" * 5000})
    expect(code == 413, "an oversized body is refused with 413 (got %d)" % code)
    c = socket.create_connection(("127.0.0.1", rig.port), timeout=10)
    c.sendall(("POST /api/run HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nX-Flexctl: 1\r\n"
               "Authorization: Bearer %s\r\nTransfer-Encoding: chunked\r\n\r\n"
               % (rig.port, rig.token)).encode() + b"1000\r\n" + b"x" * 4096)
    head = c.recv(4096).split(b"\r\n", 1)[0]
    c.close()
    expect(b" 411 " in head, "a chunked body is refused with 411 (%r)" % head)
    code, data = rig.control("/api/run", {"scheme": "MP", "cmd": "identify"})
    expect(code == 400, "a body that names its own command is refused with 400")
    code, data = rig.control("/api/run", {"scheme": "XX"})
    expect(code == 400 and b"unknown scheme" in data, "a bad scheme is refused with 400")
    code, data = rig.control("/api/setpoint", {"deg": 10})
    expect(code == 409, "a setpoint without a run is 409 (the service's not_running)")
    expect(rig.status()["state"] == "idle" and "last_run" not in rig.status(),
           "none of the refused requests reached the rig")

    # A flood: the bucket empties and refuses with 429, a stop still gets through.
    codes = [rig.request("GET", "/api/status")[0] for _ in range(80)]
    expect(429 in codes, "a flood of requests is refused with 429 (%d of 80)" % codes.count(429))
    code, _ = rig.control("/api/stop", token=False)
    expect(code == 200, "stop gets through the flood without a token")
    time.sleep(1.0)  # the bucket refills at 20 requests a second

    # Streams: a reader that never reads costs the others nothing; the fifth is refused.
    code, data = rig.control("/api/run", {"scheme": "MP", "setpoint_deg": 20, "duration_s": 4})
    expect(code == 200, "a run with the token starts (%s)" % data[:120])
    stalled = sse_reader(rig.port)
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    readers = [sse_reader(rig.port) for _ in range(3)]
    code, _ = rig.request("GET", "/api/events")
    expect(code == 503, "a fifth live view is refused with 503 (got %d)" % code)
    samples = [e["job"]["progress"]["sample"] for e in read_events(readers[0], 100)
               if e.get("job")]
    expect(len(samples) > 50 and samples[-1] > samples[0],
           "a reading stream gets advancing samples beside a stalled one")
    for r in readers:
        r.close()
    wait_for(lambda: rig.status().get("last_run"), "the end of the run")
    last = rig.status()["last_run"]
    expect(last["exit"] == "duration_elapsed" and last["loop"]["telemetry_dropped"] == 0,
           "the run ended on time with every record written (%s, dropped %d)"
           % (last["exit"], last["loop"]["telemetry_dropped"]))
    stalled.close()

    # The past runs: listed with their metrics, their files served, nothing outside them.
    code, data = rig.request("GET", "/api/runs")
    runs = json.loads(data)["runs"]
    expect(code == 200 and len(runs) == 1 and runs[0]["run"]["exit"] == "duration_elapsed"
           and runs[0]["metrics"]["runs"][0]["scheme"] == "MP",
           "the past run is listed with its run.json and metrics")
    expect("telemetry.csv" in runs[0]["files"], "the run's files are listed")
    code, data = rig.request("GET", "/runs/%s/telemetry.csv" % runs[0]["name"])
    expect(code == 200 and data.startswith(b"# flexctl serve run MP"),
           "the run's CSV downloads")
    for path in ("/runs/../web.token", "/runs/%2e%2e/web.token", "/../web.token"):
        code, data = rig.request("GET", path)
        expect(code in (400, 404) and rig.token.encode() not in data,
               "%s does not leave the served folders (%d)" % (path, code))


def headless_chromium():
    """Debian's Chromium through its chromedriver (no selenium-manager in the package);
    --no-sandbox because CI runs as root."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--window-size=1400,900"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)


def browser_checks(rig, screenshot):
    from selenium.webdriver.common.by import By

    driver = headless_chromium()
    try:
        base = "http://127.0.0.1:%d/" % rig.port
        driver.get(base + "#token=" + rig.token)
        expect(driver.title == "flexctl live view", "the page loads")
        wait_for(lambda: driver.execute_script("return window.flexctl.limits"),
                 "the stream's hello")
        expect(driver.execute_script("return localStorage.getItem('flexctl-token')") == rig.token
               and "token" not in driver.current_url, "the token is kept, out of the address bar")

        # A run started from the page runs.
        driver.find_element(By.ID, "scheme").send_keys("MP")
        sp = driver.find_element(By.ID, "setpoint")
        sp.clear()
        sp.send_keys("25")
        du = driver.find_element(By.ID, "duration")
        du.clear()
        du.send_keys("0")
        driver.find_element(By.ID, "btn-run").click()
        wait_for(lambda: rig.status()["state"] == "running", "the run from the page")
        job = rig.status()["job"]
        expect(job["scheme"] == "MP" and job["setpoint_deg"] == 25, "a run started from the page runs")

        # The charts redraw at 20 Hz or more and their latest values move.
        wait_for(lambda: driver.execute_script("return window.flexctl.latest"), "a drawn sample")
        r0 = driver.execute_script("return window.flexctl.redraws")
        l0 = driver.execute_script("return window.flexctl.latest")
        time.sleep(3.0)
        r1 = driver.execute_script("return window.flexctl.redraws")
        l1 = driver.execute_script("return window.flexctl.latest")
        rate = (r1 - r0) / 3.0
        expect(rate >= 20.0, "the charts redraw at %.1f Hz (>= 20)" % rate)
        expect(l1["sample"] > l0["sample"] and l1["theta_deg"] != l0["theta_deg"],
               "the charts' latest values change (sample %d -> %d)" % (l0["sample"], l1["sample"]))
        # What the page received, a sample every decimation step: 50 Hz events of a 100 Hz loop
        # are 2 samples apart (the service thread may skip one when it is late; never more).
        trail = driver.execute_script("return window.flexctl.trail")
        gaps = sorted(b["sample"] - a["sample"] for a, b in zip(trail, trail[1:]))
        expect(len(gaps) > 100 and gaps[len(gaps) // 2] == 2,
               "the page gets a sample every decimation step (median gap %d of %d)"
               % (gaps[len(gaps) // 2], len(gaps)))

        # A setpoint changed from the page shows in the telemetry.
        ns = driver.find_element(By.ID, "new-setpoint")
        ns.clear()
        ns.send_keys("10")
        driver.find_element(By.ID, "btn-setpoint").click()
        wait_for(lambda: driver.execute_script("return window.flexctl.latest.setpoint_deg") == 10,
                 "the new setpoint on the page")
        expect(True, "a setpoint changed from the page shows in the stream")
        time.sleep(1.5)
        if screenshot:
            driver.save_screenshot(screenshot)
            expect(os.path.getsize(screenshot) > 10000, "a screenshot saved to " + screenshot)
        page_rows = driver.execute_script("return window.flexctl.trail")

        # Without the token the controls are refused (403), and stop still works.
        driver.execute_script("localStorage.removeItem('flexctl-token');"
                              "window.flexctl.lastControl = null")
        driver.find_element(By.ID, "btn-identify").click()
        wait_for(lambda: driver.execute_script("return window.flexctl.lastControl"), "an answer")
        expect(driver.execute_script("return window.flexctl.lastControl.status") == 403,
               "without the token a control button is refused (403)")
        driver.find_element(By.ID, "btn-stop").click()
        wait_for(lambda: driver.execute_script(
            "return window.flexctl.lastControl.path") == "/api/stop", "the stop's answer")
        expect(driver.execute_script("return window.flexctl.lastControl.status") == 200,
               "stop works without the token")
        last = wait_for(lambda: rig.status().get("last_run"), "the end of the run")
        expect(last["exit"] == "stop_requested" and last["outputs_zeroed"],
               "stop from the page ends the run with the outputs zeroed")
        wait_for(lambda: driver.execute_script("return window.flexctl.runs") == 1,
                 "the past run on the page")
        link = driver.find_element(By.CSS_SELECTOR, "#runs a[download]")
        expect(link.get_attribute("href").endswith("/telemetry.csv"),
               "the page lists the past run with its CSV to download")

        # The telemetry agrees: the page's values at its sample, the new setpoint, 0 V at the end.
        with open(os.path.join(last["run_dir"], "telemetry.csv")) as f:
            rows = list(csv.DictReader(r for r in f if not r.startswith("#")))
        by_sample = {int(r["sample"]): r for r in rows}
        # The CSV and the JSON both print 10 significant digits: they agree to a few units of
        # the 10th digit.
        def close(a, b):
            return abs(a - b) <= 1e-8 * max(1.0, abs(a))
        bad = [p for p in page_rows
               if not (close(float(by_sample[p["sample"]]["theta_meas_deg"]), p["theta_deg"])
                       and close(float(by_sample[p["sample"]]["v_m_v"]), p["v_m"])
                       and close(float(by_sample[p["sample"]]["v_oc_v"]), p["vibration_v"])
                       and close(float(by_sample[p["sample"]]["tip_mm"]), p["tip_mm"]))]
        expect(not bad, "the page's last %d values are the telemetry's at their samples (%s)"
               % (len(page_rows), bad[:1]))
        expect(any(float(r["setpoint_deg"]) == 10.0 for r in rows),
               "the page's setpoint change is in the telemetry's setpoint_deg column")
        # 0 V commanded; applied within one LSB of the 16-bit +-10 V DAC behind the amplifier
        # gains of lab-rig (2.4 and 20 V/V), the quantisation of a 0 V code.
        lsb = 20.0 / 65536
        end = rows[-1]
        expect(float(end["v_m_cmd_v"]) == 0.0 and float(end["v_p_cmd_v"]) == 0.0
               and abs(float(end["v_m_v"])) <= 2.4 * lsb and abs(float(end["v_p_v"])) <= 20 * lsb,
               "the run's last sample wrote 0 V (v_m %s, v_p %s)" % (end["v_m_v"], end["v_p_v"]))
        # The refused control above is logged as a failed load; that one is expected.
        severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"
                  and "/api/identify - " not in e["message"]]
        expect(not severe, "no errors in the browser console (%s)" % severe[:2])
    finally:
        driver.quit()


def main():
    flexctl, mode = sys.argv[1], sys.argv[2]
    screenshot = sys.argv[4] if len(sys.argv) > 4 and sys.argv[3] == "--screenshot" else None
    if mode == "browser" and not (shutil.which("chromium") and shutil.which("chromedriver")):
        print("chromium and chromium-driver are required (tools/install-deps)")
        return 1
    rig = Rig(flexctl)
    ok = False
    try:
        if mode == "http":
            http_checks(rig)
        else:
            browser_checks(rig, screenshot)
        ok = True
    finally:
        rig.close()
        if not ok:
            print("--- serve.log\n" + rig.log("serve.log")[-3000:])
            print("--- web.log\n" + rig.log("web.log")[-3000:])
        shutil.rmtree(rig.dir, ignore_errors=True)
    print("all web checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
