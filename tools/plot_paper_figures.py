#!/usr/bin/env python3
"""Figures of the README's "How close to the paper" from flexctl's own runs (tools/paper_figures).

usage: plot_paper_figures.py WORK OUT

WORK holds what tools/paper_figures ran: sample_time.json (the sweep of paper-simulation over
Ts), ts10/ (simulate --out of paper-simulation at its Ts of 10 ms, all schemes) with ts10.json,
rho<rho>/ (MP with both move suppressions at rho) with rho<rho>.json, and analyze_NC.json,
analyze_PC.json. OUT gets sample_time.png, move_suppression.png, decentralised_pzt.png,
pzt_voltage.png and summary.md (the numbers the README quotes).
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_simulation import load  # noqa: E402

SAMPLE_TIMES_MS = [5, 10, 20, 50]
RHOS = ["0.03", "0.1", "0.3"]  # 0.1 is the preset's (the ts10 run)
PAPER_TABLE4 = {"NC": (7.85, 1.48), "MC": (2.04, 2.59), "PC": (1.71, 2.58), "MP": (0.46, 3.66)}
SCHEMES = ["NC", "MC", "PC", "MP"]
PZT_LIMIT_V = 200.0  # the lab-rig preset's PZT amplifier limit
DPI = 100


def runs(path):
    with open(path) as f:
        return {r["scheme"]: r for r in json.load(f)["runs"]}


def fmt(v, spec):
    return "null" if v is None else format(v, spec)


def tip_panel(ax, trace, m, label, color):
    """One run's tip against time, the [14, 15] s window shaded, its metrics in the title."""
    ax.plot(trace["t_s"], trace["tip_mm"], lw=0.6, color=color)
    ax.axvspan(14, 15, color="0.85", lw=0)
    ax.set_ylabel("tip [mm]")
    ax.set_title(f"{label}: max tip in [14, 15] s {fmt(m['tip_max_14_15_mm'], '.3g')} mm, "
                 f"damping {fmt(m['damping_ratio_pct'], '.2f')} %", fontsize=9, loc="left")
    ax.grid(True, lw=0.3)


def save(fig, out, name):
    fig.tight_layout()
    fig.savefig(os.path.join(out, name), dpi=DPI)
    plt.close(fig)


def finish_time_plot(fig, ax, ylabel, title, out, name):
    """Labels a one-axes time plot and writes it."""
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title, fontsize=10)
    save(fig, out, name)


def sweep_means(path, key):
    """{(value of key as float, scheme): the point's mean metrics} of a flexctl sweep's JSON."""
    with open(path) as f:
        doc = json.load(f)
    return {(float(p["values"][key]), p["scheme"]): p["mean"] for p in doc["points"]}


def sample_time(work, out, lines):
    means = sweep_means(os.path.join(work, "sample_time.json"), "loop.period_ms")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for metric, paper_col, ax, ylabel in (
            ("tip_max_14_15_mm", 0, axes[0], "max |tip| in [14, 15] s [mm]"),
            ("damping_ratio_pct", 1, axes[1], "damping ratio within 15 s [%]")):
        for i, s in enumerate(SCHEMES):
            pts = [(ts, means[(ts, s)][metric]) for ts in SAMPLE_TIMES_MS
                   if means[(ts, s)][metric] is not None]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=f"C{i}",
                    label=f"{s} (flexctl)")
            ax.axhline(PAPER_TABLE4[s][paper_col], color=f"C{i}", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(SAMPLE_TIMES_MS)
        ax.set_xticklabels([str(t) for t in SAMPLE_TIMES_MS])
        ax.set_xlabel("sample time Ts [ms]")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("dotted: the paper's Table 4", fontsize=9)
    axes[1].set_title("dotted: the paper's Table 4; MC: null (mode 1 overdamped) below 50 ms",
                      fontsize=9)
    fig.suptitle("paper-simulation with only the sample time changed (the paper does not print "
                 "it): flexctl sweep --vary loop.period_ms=5,10,20,50", fontsize=10)
    save(fig, out, "sample_time.png")
    lines += ["## Sample time (paper-simulation, `flexctl sweep --vary loop.period_ms=5,10,20,50`)",
              "",
              "| Ts [ms] | " + " | ".join(f"{s} tip [mm] / damping [%]" for s in SCHEMES) + " |",
              "|---" * (len(SCHEMES) + 1) + "|"]
    for ts in SAMPLE_TIMES_MS:
        cells = [f"{fmt(means[(ts, s)]['tip_max_14_15_mm'], '.3g')} / "
                 f"{fmt(means[(ts, s)]['damping_ratio_pct'], '.2f')}" for s in SCHEMES]
        lines.append(f"| {ts} | " + " | ".join(cells) + " |")
    lines.append("")


def move_suppression(work, out, lines):
    dirs = {"0.03": "rho0.03", "0.1": "ts10", "0.3": "rho0.3"}
    fig, axes = plt.subplots(len(RHOS), 1, figsize=(9, 6.5), sharex=True)
    lines += ["## Move suppression (MP, both rho)", "",
              "| rho | tip [mm] | damping [%] | max v_m [V] | max v_p [V] |", "|---|---|---|---|---|"]
    for ax, rho in zip(axes, RHOS):
        m = runs(os.path.join(work, dirs[rho] + ".json"))["MP"]
        tip_panel(ax, load(os.path.join(work, dirs[rho]), "MP"), m,
                  f"MP, rho = {rho}{' (preset)' if rho == '0.1' else ''}", "C3")
        lines.append(f"| {rho} | {fmt(m['tip_max_14_15_mm'], '.3g')} | "
                     f"{fmt(m['damping_ratio_pct'], '.2f')} | {m['motor_v_peak']:.3g} | "
                     f"{m['pzt_v_peak']:.3g} |")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("lambda = rho sum a_k^2 on both MVs: the paper names lambda but prints no value",
                 fontsize=10)
    save(fig, out, "move_suppression.png")
    lines.append("")


def decentralised_pzt(work, out, lines):
    nc, pc = load(os.path.join(work, "ts10"), "NC"), load(os.path.join(work, "ts10"), "PC")
    m = runs(os.path.join(work, "ts10.json"))
    poles = {}
    for s in ("NC", "PC"):
        with open(os.path.join(work, f"analyze_{s}.json")) as f:
            poles[s] = json.load(f)["vibration"]
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for tr, s, c in ((nc, "NC", "C0"), (pc, "PC", "C2")):
        v = poles[s]
        ax.plot(tr["t_s"], tr["tip_mm"], lw=0.6, color=c,
                label=f"{s}: tip {m[s]['tip_max_14_15_mm']:.3g} mm in [14, 15] s; dominant pole "
                      f"{v['damped_freq_hz']:.3f} Hz at {v['damping_pct']:.2f} %")
    finish_time_plot(fig, ax, "tip [mm]",
                     "paper-simulation: the decentralised PZT loop (PC) adds no damping to mode 1",
                     out, "decentralised_pzt.png")
    lines += ["## Decentralised PZT loop (Ts 10 ms)", "",
              "| scheme | tip [mm] | damping [%] | dominant pole (flexctl analyze) |",
              "|---|---|---|---|"]
    for s in ("NC", "PC"):
        v = poles[s]
        lines.append(f"| {s} | {m[s]['tip_max_14_15_mm']:.3g} | "
                     f"{fmt(m[s]['damping_ratio_pct'], '.2f')} | {v['damped_freq_hz']:.3f} Hz, "
                     f"{v['damping_pct']:.2f} % |")
    lines.append("")


def pzt_voltage(work, out, lines):
    m = runs(os.path.join(work, "ts10.json"))
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for s, c in (("PC", "C2"), ("MP", "C3"), ("MIMO", "C4")):
        tr = load(os.path.join(work, "ts10"), s)
        ax.plot(tr["t_s"], tr["v_p_v"], lw=0.6, color=c,
                label=f"{s}: max |v_p| {m[s]['pzt_v_peak']:.0f} V")
    ax.axhline(PZT_LIMIT_V, color="k", ls="--", lw=0.8, label="+-200 V: lab-rig PZT amplifier")
    ax.axhline(-PZT_LIMIT_V, color="k", ls="--", lw=0.8)
    ax.set_xlim(0, 5)
    finish_time_plot(fig, ax, "PZT voltage [V]",
                     "paper-simulation: the unconstrained law asks the 0.5 mm PZT films for kV",
                     out, "pzt_voltage.png")
    lines += ["## PZT voltage of the unconstrained law (Ts 10 ms)", "",
              "| scheme | max v_p [V] |", "|---|---|"]
    for s in ("PC", "MP", "MIMO"):
        lines.append(f"| {s} | {m[s]['pzt_v_peak']:.0f} |")
    lines.append("")


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    work, out = argv[1], argv[2]
    os.makedirs(out, exist_ok=True)
    lines = ["# Numbers behind docs/figures (written by tools/paper_figures)", ""]
    sample_time(work, out, lines)
    move_suppression(work, out, lines)
    decentralised_pzt(work, out, lines)
    pzt_voltage(work, out, lines)
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(lines))
    print(f"figures and summary.md written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
