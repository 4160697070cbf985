#!/usr/bin/env python3
"""Figures like Hassan et al. 2007, Figs. 6-13, from `flexctl simulate --out DIR`.

usage: plot_simulation.py DIR SCHEME [SCHEME ...]

Reads DIR/trace_<SCHEME>.csv (plant truth on the sub-step grid) and writes, for every scheme
other than NC, DIR/fig_<SCHEME>.png: joint angle, tip deflection, motor voltage and PZT voltage
of that scheme against NC (the paper's baseline), plus DIR/fig_tip_all.png with every scheme.
"""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load(directory, scheme):
    path = os.path.join(directory, f"trace_{scheme}.csv")
    # genfromtxt's names=True would take the first '#' line for the column names: skip them.
    with open(path) as f:
        leading = 0
        for line in f:
            if not line.startswith("#"):
                break
            leading += 1
    return np.genfromtxt(path, delimiter=",", names=True, skip_header=leading)


def main(argv):
    if len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    directory, schemes = argv[1], argv[2:]
    traces = {s: load(directory, s) for s in schemes}
    panels = [("theta_deg", "joint angle [deg]"), ("tip_mm", "tip deflection [mm]"),
              ("v_m_v", "motor voltage [V]"), ("v_p_v", "PZT voltage [V]")]
    base = traces.get("NC")
    for s, tr in traces.items():
        if s == "NC" and len(traces) > 1:
            continue
        fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
        for ax, (col, label) in zip(axes, panels):
            if base is not None and s != "NC":
                ax.plot(base["t_s"], base[col], color="0.6", lw=0.8, label="NC")
            ax.plot(tr["t_s"], tr[col], color="C0", lw=0.8, label=s)
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3)
            ax.legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(f"flexctl simulate: {s}" + (" against NC" if s != "NC" else ""))
        fig.tight_layout()
        fig.savefig(os.path.join(directory, f"fig_{s}.png"), dpi=110)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4))
    for s, tr in traces.items():
        ax.plot(tr["t_s"], tr["tip_mm"], lw=0.8, label=s)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tip deflection [mm]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(directory, "fig_tip_all.png"), dpi=110)
    plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
