#!/usr/bin/python3
"""Independent reference of flexctl's paper-simulation baseline (numpy and scipy only).

usage: /usr/bin/python3 tools/paper_reference.py [--out DIR] [--check]

Written from the paper (Hassan, Dubay, Li and Wang, Mechatronics 17 (2007) 311-323, Eqs. 1-36,
Tables 1-3) and from the choices the README states for the paper-simulation preset, without
reading or calling any flexctl code. It computes
  1. the assumed-modes plant (Eqs. 1-24) with the clamped-free modes in their classical,
     un-normalised form (phi_i(L) = +-2, flexctl uses phi_i(L) = 1), the beam integrals in
     closed form, the PZT patch integrals by adaptive quadrature (scipy.integrate.quad), and
     Eq. 9's omega_i as the bare beam's cantilever frequency (beta_i L)^2 / L^2 sqrt(EI / rho A);
  2. the exact zero-order-hold step responses of V_theta and V_oc to v_m and v_p at Ts = 10 ms
     (scipy.signal.cont2discrete);
  3. the closed loops of NC, MC, PC, MP (section 4) and of the centralised 2 x 2 (MIMO) with the
     unconstrained DMC law (Eqs. 25-36): the prediction in the direct form of Eq. 29 (a sum over
     every past move, not flexctl's recursive profile), the bias correction of Eqs. 30-31, the
     first-order PDT of Eq. 32 and K = (A^T Q A + R)^-1 A^T Q by scipy.linalg.solve;
  4. the Table 4 metrics of a 20 s run of each scheme on the 1 ms plant grid, with the README's
     definitions (zero-phase Butterworth by scipy.signal.sosfiltfilt).

It writes, under DIR (default tests/data/golden):
  paper_simulation_step_responses.csv  a_k of the four pairs, k = 1..200 and every 10th to 3000
  paper_simulation_closed_loop.csv     y, u and the tip of each scheme at the samples of 15 s
  paper_simulation_metrics.csv         the metrics of each scheme over 20 s
The first two are compared with flexctl by tests/integration/paper_golden_test.cpp
(PaperSimulationGolden), the third with `flexctl simulate`'s metrics by
tests/integration/paper_metrics_test.cpp.

Regenerate on purpose only, when the model or the law is meant to change:
  /usr/bin/python3 tools/paper_reference.py          # rewrites tests/data/golden/paper_*.csv
  /usr/bin/python3 tools/paper_reference.py --check  # compares with the committed files instead
Debian's interpreter is named because tools/install-deps installs python3-numpy and
python3-scipy for it; a pyenv or venv python3 earlier on PATH usually lacks them.
"""
import argparse
import math
import os
import sys

try:
    import numpy as np
    import scipy.integrate
    import scipy.linalg
    import scipy.optimize
    import scipy.signal
except ImportError as e:  # pragma: no cover - depends on the machine
    sys.exit(f"paper_reference.py: {e}; install python3-numpy and python3-scipy "
             "(tools/install-deps) and run it with /usr/bin/python3")

# ---------------------------------------------------------------------------------------------
# Table 1 (beam), Table 2 (motor), Table 3 (PVDF sensor, PZT actuators).
RHO = 2700.0           # density [kg / m^3]
E_BEAM = 6.9e10        # Young's modulus [N / m^2]
LENGTH = 1.0           # L [m]
WIDTH = 0.035          # W_b [m]
THICK = 0.0019         # t_b [m]
J_HUB = 0.14           # motor-fixture inertia [kg m^2]
B_M = 0.95             # viscous friction [N m s / rad]
K_U = 0.06             # torque constant [N m / V]
K_THETA = 0.3979       # potentiometer gain [V / rad]
PVDF = dict(d31=23e-12, E=2e9, width=0.035, cap=2.7e-6, start=0.0, end=0.5)
PZT = dict(d31=175e-12, E=6.5e10, width=0.025, thick=5e-4)
# The paper-simulation choices the paper leaves open (README, "How close to the paper"): two
# PZT sites 25 mm long at 0.075 m and 0.15 m, a film on each side wired to add, one voltage.
PZT_SITES = [(0.075, 0.1), (0.15, 0.175)]
FILMS_PER_SITE = 2
N_MODES = 4
ZETA = 0.01
TS = 0.01              # loop period [s]
DT = 0.001             # plant grid of the metrics [s]
MODEL_LENGTH = 3000    # 30 s of step coefficients
SETPOINT_DEG = 45.0
PDT_TAU_THETA = 2.5    # [s]; alpha = 0 on V_oc
P_THETA, P_OC = 10, 16     # prediction horizons (paper, section 4)
NU_M, NU_P = 2, 3          # move horizons
RHO_M, RHO_P = 0.1, 0.1    # lambda = rho * sum_{k <= P} a_k^2 of the CV's own pair
GOLDEN_SAMPLES = 1500      # 15 s closed loops for the trajectories
METRIC_SECONDS = 20.0      # flexctl simulate's default run

THETA, OC = 0, 1
MOTOR, PZT_IN = 0, 1
SCHEMES = {  # controllers as (CVs, MVs), section 4
    "NC": [((THETA,), (MOTOR,))],
    "MC": [((THETA, OC), (MOTOR,))],
    "PC": [((THETA,), (MOTOR,)), ((OC,), (PZT_IN,))],
    "MP": [((THETA, OC), (MOTOR,)), ((OC,), (PZT_IN,))],
    "MIMO": [((THETA, OC), (MOTOR, PZT_IN))],
}


# ---------------------------------------------------------------------------------------------
# Plant (Eqs. 1-24).
class Mode:
    """phi(r) = cosh br - cos br - sigma (sinh br - sin br), written with exponentials so that
    the growing and decaying parts do not cancel: cosh x - sigma sinh x
    = (1 - sigma) e^x / 2 + (1 + sigma) e^-x / 2."""

    def __init__(self, i):
        # 1 + cos x cosh x = 0 has one root in each [(i - 1) pi, i pi]; cos x + 1 / cosh x has
        # the same roots and stays bounded.
        self.bl = scipy.optimize.brentq(lambda x: math.cos(x) + 1.0 / math.cosh(x),
                                        (i - 1) * math.pi + 1e-9, i * math.pi, xtol=1e-15,
                                        rtol=4 * np.finfo(float).eps, maxiter=200)
        b = self.bl
        self.beta = b / LENGTH
        self.sigma = (math.cosh(b) + math.cos(b)) / (math.sinh(b) + math.sin(b))
        # 1 - sigma = (sin b - cos b - e^-b) / (sinh b + sin b), free of cancellation.
        one_minus_sigma = (math.sin(b) - math.cos(b) - math.exp(-b)) / (math.sinh(b) + math.sin(b))
        self.cp = 0.5 * one_minus_sigma   # coefficient of e^x
        self.cm = 0.5 * (1.0 + self.sigma)  # coefficient of e^-x

    def d(self, r, order):
        """order-th derivative of phi at r."""
        x = self.beta * r
        ep, em = self.cp * math.exp(x), self.cm * math.exp(-x)
        c, s = math.cos(x), math.sin(x)
        v = [ep + em - c + self.sigma * s,
             ep - em + s + self.sigma * c,
             ep + em + c - self.sigma * s][order]
        return v * self.beta ** order


def plant():
    """Continuous state space x' = A x + B u, y = C x with x = [q; q'], q = [theta, q_1..q_N],
    u = [v_m, v_p], y = [V_theta, V_oc]; plus the tip row (w(L) [m] from x)."""
    modes = [Mode(i) for i in range(1, N_MODES + 1)]
    n = N_MODES + 1
    rho_a = RHO * WIDTH * THICK
    ei = E_BEAM * WIDTH * THICK ** 3 / 12.0
    M = np.zeros((n, n))
    K = np.zeros((n, n))
    H = np.zeros((n, n))
    M[0, 0] = J_HUB + rho_a * LENGTH ** 3 / 3.0
    H[0, 0] = B_M
    for i, m in enumerate(modes, start=1):
        # Closed forms of the classical shapes: int phi_i phi_j = L d_ij,
        # int phi_i'' phi_j'' = beta^4 L d_ij, int r phi_i = phi_i''(0) / beta^4 = 2 / beta^2.
        M[i, i] = rho_a * LENGTH
        M[0, i] = M[i, 0] = rho_a * 2.0 / m.beta ** 2
        K[i, i] = ei * m.beta ** 4 * LENGTH
        omega = m.bl ** 2 / LENGTH ** 2 * math.sqrt(ei / rho_a)  # bare cantilever (Eq. 9)
        H[i, i] = 2.0 * ZETA * M[i, i] * omega
    # PZT films (Eqs. 12, 14, 16, 17), full K_P.
    k_film = PZT["E"] * PZT["width"] * PZT["thick"] * THICK ** 2 / 4.0
    f_film = PZT["d31"] * PZT["E"] * PZT["width"] * THICK / 2.0
    f_p = np.zeros(n)
    for rs, re in PZT_SITES:
        for a, ma in enumerate(modes, start=1):
            f_p[a] += FILMS_PER_SITE * f_film * (ma.d(re, 1) - ma.d(rs, 1))
            for b, mb in enumerate(modes, start=1):
                val, _ = scipy.integrate.quad(lambda r: ma.d(r, 2) * mb.d(r, 2), rs, re,
                                              epsabs=0.0, epsrel=1e-13, limit=200)
                K[a, b] += FILMS_PER_SITE * k_film * val
    F = np.zeros((n, 2))
    F[0, MOTOR] = K_U
    F[:, PZT_IN] = f_p
    # Sensors (Eqs. 10, 11, 21, 24).
    w_v = PVDF["d31"] * PVDF["E"] * PVDF["width"] * THICK / (2.0 * PVDF["cap"])
    C = np.zeros((2, 2 * n))
    C[THETA, 0] = K_THETA
    tip = np.zeros(2 * n)
    for i, m in enumerate(modes, start=1):
        C[OC, i] = w_v * (m.d(PVDF["end"], 1) - m.d(PVDF["start"], 1))
        tip[i] = m.d(LENGTH, 0)
    # Eqs. 22-23.
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -scipy.linalg.solve(M, K, assume_a="pos")
    A[n:, n:] = -scipy.linalg.solve(M, H, assume_a="pos")
    B = np.zeros((2 * n, 2))
    B[n:, :] = scipy.linalg.solve(M, F, assume_a="pos")
    return A, B, C, tip


def zoh(A, B, dt):
    Ad, Bd, _, _, _ = scipy.signal.cont2discrete((A, B, np.eye(A.shape[0]), 0.0), dt, "zoh")
    return Ad, Bd


def step_responses(Ad, Bd, C, n):
    """a[k - 1, cv, mv] = response of cv at t = k Ts to a unit step of mv from rest."""
    a = np.zeros((n, 2, 2))
    for mv in range(2):
        x = np.zeros(Ad.shape[0])
        for k in range(n):
            x = Ad @ x + Bd[:, mv]
            a[k, :, mv] = C @ x
    return a


# ---------------------------------------------------------------------------------------------
# DMC (Eqs. 25-36).
class StepModel:
    def __init__(self, coefficients, integrating):
        self.c = np.asarray(coefficients)
        self.integrating = integrating

    def at(self, k):
        """a_k for an array of k >= 0: a_0 = 0; beyond Nm a constant slope (integrating) or the
        last value."""
        k = np.asarray(k)
        nm = len(self.c)
        out = np.where(k >= 1, self.c[np.clip(k, 1, nm) - 1], 0.0)
        if self.integrating:
            slope = self.c[-1] - self.c[-2]
            out = np.where(k > nm, self.c[-1] + (k - nm) * slope, out)
        return out


class Controller:
    """One unconstrained DMC controller over its own CVs and MVs."""

    def __init__(self, cvs, mvs, models):
        self.cvs, self.mvs = cvs, mvs
        self.models = models  # models[cv][mv]
        horizon = {THETA: P_THETA, OC: P_OC}
        moves = {MOTOR: NU_M, PZT_IN: NU_P}
        self.P = [horizon[i] for i in cvs]
        self.nu = [moves[j] for j in mvs]
        lam = {MOTOR: RHO_M * np.sum(models[THETA][MOTOR].at(np.arange(1, P_THETA + 1)) ** 2),
               PZT_IN: RHO_P * np.sum(models[OC][PZT_IN].at(np.arange(1, P_OC + 1)) ** 2)}
        self.alpha = [math.exp(-TS / PDT_TAU_THETA) if i == THETA else 0.0 for i in cvs]
        blocks = []
        for i, P in zip(cvs, self.P):
            row = []
            for j, nu in zip(mvs, self.nu):
                # Eq. 25: element (k, m) = a_{k - m + 1}, k = 1..P, m = 1..nu (zero above).
                kk, mm = np.meshgrid(np.arange(1, P + 1), np.arange(1, nu + 1), indexing="ij")
                row.append(models[i][j].at(np.maximum(kk - mm + 1, 0)) * (kk >= mm))
            blocks.append(np.hstack(row))
        dyn = np.vstack(blocks)
        r = np.concatenate([np.full(nu, lam[j]) for j, nu in zip(mvs, self.nu)])
        hess = dyn.T @ dyn + np.diag(r)  # Q = I
        gain = scipy.linalg.solve(hess, dyn.T, assume_a="pos")
        first = np.cumsum([0] + self.nu[:-1])
        self.k1 = gain[first, :]  # first move of each MV
        self.history = {j: [] for j in mvs}  # applied moves du_j(0), du_j(1), ...

    def move(self, y, y_sp):
        """du of this controller's MVs from the measurement y (both plant outputs)."""
        e = []
        for i, P, alpha in zip(self.cvs, self.P, self.alpha):
            k = np.arange(1, P + 1)
            # Eq. 29 with the bias of Eqs. 30-31: yhat(t + k | t) = y(t) + sum over past moves
            # du_j(t - d) (a_{k + d} - a_d), d >= 1.
            f = np.full(P, y[i])
            for j in self.mvs:
                past = np.asarray(self.history[j][::-1])  # du(t - 1), du(t - 2), ...
                if past.size:
                    d = np.arange(1, past.size + 1)
                    m = self.models[i][j]
                    f += (m.at(k[:, None] + d[None, :]) - m.at(d)[None, :]) @ past
            s = alpha ** k * y[i] + (1.0 - alpha ** k) * y_sp[i]  # Eq. 32
            e.append(s - f)
        return self.k1 @ np.concatenate(e)

    def commit(self, du_applied):
        for j, du in zip(self.mvs, du_applied):
            self.history[j].append(du)


def closed_loop(scheme, models, Ad1, Bd1, C, tip_row, samples):
    """Runs a scheme from rest for `samples` periods: y, u and the tip at every sample, and the
    1 ms grid (t, theta [deg], tip [mm], v_m, v_p applied over the step before)."""
    ctrls = [Controller(cvs, mvs, models) for cvs, mvs in SCHEMES[scheme]]
    y_sp = np.array([K_THETA * math.radians(SETPOINT_DEG), 0.0])
    sub = int(round(TS / DT))
    x = np.zeros(Ad1.shape[0])
    u = np.zeros(2)
    rows = []
    grid = [(0.0, 0.0, 0.0, 0.0, 0.0)]
    for n in range(samples + 1):
        y = C @ x
        u_new = u.copy()
        moves = [c.move(y, y_sp) for c in ctrls]
        for c, du in zip(ctrls, moves):
            for j, d in zip(c.mvs, du):
                u_new[j] = u[j] + d
        for c in ctrls:
            c.commit([u_new[j] - u[j] for j in c.mvs])
        u = u_new
        rows.append((n, y[THETA], y[OC], u[MOTOR], u[PZT_IN], 1e3 * tip_row @ x))
        if n == samples:
            break
        for s in range(1, sub + 1):
            x = Ad1 @ x + Bd1 @ u
            grid.append(((n * sub + s) * DT, math.degrees(x[0]), 1e3 * tip_row @ x, u[0], u[1]))
    return rows, np.array(grid)


# ---------------------------------------------------------------------------------------------
# Metrics (README, "Metric definitions").
LOWPASS_ORDER = 8
LOWPASS_HZ = 5.0
FLOOR_FACTOR = 2.0
FLOOR_RELATIVE = 1e-4
MIN_HALF_CYCLES = 6
LARGEST_PEAK_TOLERANCE = 0.01


def at_or_after(t, mark):
    return t >= mark - 1e-9


def damping_pct(t, tip, t_end):
    fs = 1.0 / (t[1] - t[0])
    sos = scipy.signal.butter(LOWPASS_ORDER, LOWPASS_HZ, fs=fs, output="sos")
    y = scipy.signal.sosfiltfilt(sos, tip)
    inside = t <= t_end + 1e-9
    y = y[inside]
    ext = [i for i in range(1, len(y) - 1)
           if (y[i] > y[i - 1] and y[i + 1] <= y[i]) or (y[i] < y[i - 1] and y[i + 1] >= y[i])]
    if len(ext) < 2:
        return None
    e = y[ext]
    amp, half = np.abs(np.diff(e)), np.diff(ext)  # half cycles: amplitude, length [samples]
    start = int(np.argmax(np.abs(e) >= (1.0 - LARGEST_PEAK_TOLERANCE) * np.max(np.abs(e))))
    largest = float(np.max(amp[start:])) if amp.size > start else 0.0
    kept = []
    for k in range(start, len(amp)):
        if not (amp[k] > FLOOR_RELATIVE * largest) or half[k] < fs / (2.0 * LOWPASS_HZ):
            break
        kept.append(amp[k])
    if len(kept) < MIN_HALF_CYCLES:
        return None
    # A tail standing above the decay of the first three cycles is a noise floor.
    ends = np.asarray(ext[1:])
    tail = amp[ends >= (len(y) - 1) - fs]
    if tail.size:
        n = 0.5 * np.arange(MIN_HALF_CYCLES)
        slope, intercept = np.polyfit(n, np.log(kept[:MIN_HALF_CYCLES]), 1)
        predicted = math.exp(intercept + slope * 0.5 * (len(amp) - 1 - start))
        median = float(np.median(tail))
        if median > FLOOR_FACTOR * predicted:
            cut = next((i for i, a in enumerate(kept) if not a > FLOOR_FACTOR * median), len(kept))
            kept = kept[:cut]
            if len(kept) < MIN_HALF_CYCLES:
                return None
    slope = np.polyfit(0.5 * np.arange(len(kept)), np.log(kept), 1)[0]
    delta = -slope
    return 100.0 * delta / math.sqrt(4.0 * math.pi ** 2 + delta ** 2)


def metrics(grid):
    t, theta, tip, vm, vp = grid.T
    target = 0.98 * SETPOINT_DEG
    above = theta >= target
    t98 = None
    if above[-1]:
        first = len(above) - np.argmin(above[::-1]) if not above.all() else 0
        t98 = t[first]
    end15 = t <= 15.0 + 1e-9
    win = at_or_after(t, 14.0) & end15
    tip14 = float(np.max(np.abs(tip[win]))) if t[-1] >= 15.0 - 1e-9 else None
    after = None
    if tip14 is not None and t98 is not None and t98 <= 15.0 + 1e-9:
        after = float(np.max(np.abs(tip[at_or_after(t, t98) & end15])))
    last = at_or_after(t, t[-1] - 1.0)
    return dict(tip_max_14_15_mm=tip14, tip_max_after_rotation_mm=after,
                damping_ratio_pct=damping_pct(t, tip, min(15.0, t[-1])),
                theta_final_deg=float(np.mean(theta[last])), rotation_time_s=t98,
                motor_v_peak=float(np.max(np.abs(vm))), pzt_v_peak=float(np.max(np.abs(vp))))


# ---------------------------------------------------------------------------------------------
def fmt(v):
    return "" if v is None else repr(float(v))


# --check: the committed files must be what this script computes, up to the round-off of another
# numpy, scipy or BLAS build (about 1e-12 of a column's peak); 1e-9 is 1000x that and a million
# times below any change of the model or the law.
CHECK_REL_TOL = 1e-9


def compare(committed, computed):
    """None if the rows agree (text columns equal, numbers within CHECK_REL_TOL of the column's
    peak, nulls where nulls), else what differs first."""
    if len(committed) != len(computed):
        return f"{len(committed)} lines, computed {len(computed)}"
    rows = [(a.split(","), b.split(",")) for a, b in zip(committed, computed)
            if not b.startswith("#")]
    peak = {}
    for _, b in rows[1:]:
        for c, v in enumerate(b):
            try:
                peak[c] = max(peak.get(c, 0.0), abs(float(v)))
            except ValueError:
                pass
    for line, (a, b) in enumerate(rows):
        if len(a) != len(b):
            return f"row {line}: {len(a)} columns, computed {len(b)}"
        for c, (x, y) in enumerate(zip(a, b)):
            try:
                fx, fy = float(x), float(y)
            except ValueError:
                if x != y:
                    return f"row {line} column {c}: {x!r}, computed {y!r}"
                continue
            if abs(fx - fy) > CHECK_REL_TOL * peak.get(c, 0.0):
                return f"row {line} column {c}: {x}, computed {y}"
    return None


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    here = os.path.dirname(os.path.abspath(__file__))
    parser.add_argument("--out", default=os.path.normpath(os.path.join(here, "..", "tests", "data",
                                                                       "golden")))
    parser.add_argument("--check", action="store_true",
                        help="compare with the files in --out instead of writing them")
    args = parser.parse_args(argv[1:])

    A, B, C, tip_row = plant()
    Ad, Bd = zoh(A, B, TS)
    Ad1, Bd1 = zoh(A, B, DT)
    a = step_responses(Ad, Bd, C, MODEL_LENGTH)
    models = [[StepModel(a[:, cv, mv], cv == THETA and mv == MOTOR) for mv in range(2)]
              for cv in range(2)]

    files = {}
    keep = [k for k in range(1, MODEL_LENGTH + 1) if k <= 200 or k % 10 == 0]
    lines = ["# paper-simulation step responses from tools/paper_reference.py (independent of "
             "flexctl): sensor V per actuator V at t = k Ts, Ts = 0.01 s",
             "k,v_theta_per_v_m,v_oc_per_v_m,v_theta_per_v_p,v_oc_per_v_p"]
    for k in keep:
        c = a[k - 1]
        lines.append(f"{k},{c[0, 0]!r},{c[1, 0]!r},{c[0, 1]!r},{c[1, 1]!r}")
    files["paper_simulation_step_responses.csv"] = lines

    lines = ["# paper-simulation closed loops from tools/paper_reference.py (independent of "
             f"flexctl): {GOLDEN_SAMPLES} samples at Ts = 0.01 s from rest, setpoint "
             f"{SETPOINT_DEG:g} deg; u applied from sample n on; tip [mm]",
             "scheme,sample,v_theta_v,v_oc_v,u_m_v,u_p_v,tip_mm"]
    mlines = ["# paper-simulation Table 4 metrics from tools/paper_reference.py (independent of "
              f"flexctl): {METRIC_SECONDS:g} s per scheme on the 1 ms plant grid; empty = null",
              "scheme,tip_max_14_15_mm,tip_max_after_rotation_mm,damping_ratio_pct,"
              "theta_final_deg,rotation_time_s,motor_v_peak,pzt_v_peak"]
    for scheme in SCHEMES:
        n_metric = int(round(METRIC_SECONDS / TS))
        rows, grid = closed_loop(scheme, models, Ad1, Bd1, C, tip_row, n_metric)
        for n, vt, voc, um, up, tip in rows[:GOLDEN_SAMPLES + 1]:
            if n < 30 or n % 10 == 0:
                lines.append(f"{scheme},{n},{vt!r},{voc!r},{um!r},{up!r},{tip!r}")
        m = metrics(grid)
        mlines.append(",".join([scheme] + [fmt(m[k]) for k in (
            "tip_max_14_15_mm", "tip_max_after_rotation_mm", "damping_ratio_pct",
            "theta_final_deg", "rotation_time_s", "motor_v_peak", "pzt_v_peak")]))
        print(f"{scheme:5s} " + " ".join(f"{k}={'null' if v is None else f'{v:.6g}'}"
                                          for k, v in m.items()))
    files["paper_simulation_closed_loop.csv"] = lines
    files["paper_simulation_metrics.csv"] = mlines

    status = 0
    for name, content in files.items():
        path = os.path.join(args.out, name)
        text = "\n".join(content) + "\n"
        if args.check:
            with open(path) as f:
                problem = compare(f.read().splitlines(), content)
            print(f"{path}: {problem or 'agrees'}")
            status |= 1 if problem else 0
        else:
            with open(path, "w") as f:
                f.write(text)
            print(f"wrote {path}")
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv))
