#!/usr/bin/env python3
"""Figure of the open-loop step responses written by `flexctl model --out DIR`.

usage: plot_step_responses.py DIR/step_responses.csv [more.csv ...]

Writes step_responses.png beside the first CSV: the four pairs (V_theta and V_vib per volt of
v_m and of v_p). Further CSVs with the same columns (e.g. an identified model) are overlaid.
"""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PAIRS = [("v_theta_per_v_m", "V_theta per v_m [V/V]"), ("v_vib_per_v_m", "V_vib per v_m [V/V]"),
         ("v_theta_per_v_p", "V_theta per v_p [V/V]"), ("v_vib_per_v_p", "V_vib per v_p [V/V]")]


def leading_comments(path):
    """Number of '#' lines before the header row: genfromtxt's names=True would otherwise take
    the first comment line for the column names."""
    n = 0
    with open(path) as f:
        for line in f:
            if not line.startswith("#"):
                break
            n += 1
    return n


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for path in argv[1:]:
        d = np.genfromtxt(path, delimiter=",", comments="#", names=True,
                          skip_header=leading_comments(path))
        for ax, (col, label) in zip(axes.flat, PAIRS):
            ax.plot(d["t_s"], d[col], lw=0.8, label=os.path.basename(path))
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle("open-loop unit-step responses (ZOH)")
    fig.tight_layout()
    out = os.path.join(os.path.dirname(os.path.abspath(argv[1])), "step_responses.png")
    fig.savefig(out, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
