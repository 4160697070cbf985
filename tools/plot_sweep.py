#!/usr/bin/env python3
"""A metric of a flexctl sweep against a varied key or another metric (flexctl sweep --plot).

usage: plot_sweep.py SWEEP_JSON OUT_DIR --metric METRIC --x X

SWEEP_JSON is the output of `flexctl sweep --json` (or `sweep merge --json`). One line per
scheme and per combination of the varied keys other than X (when X is a metric, other than the
first varied key, which is taken to be what moves X); each marker is the mean of the point's
runs, its error bars +-1 sample standard deviation over them (in x too when X is a metric).
An axis whose values are all positive and span two decades or more is drawn logarithmic.
Writes OUT_DIR/<METRIC>_vs_<X>.png and OUT_DIR/<METRIC>_vs_<X>.md, the table of what is drawn
(mean +- std, and how many of the point's runs define the metric).
"""
import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

DPI = 100


def number(text):
    try:
        return float(text)
    except ValueError:
        return None


def spans_decades(values):
    """All positive and two decades or more apart: drawn on a logarithmic axis."""
    return bool(values) and min(values) > 0 and max(values) >= 100 * min(values)


def fmt(mean, std):
    if mean is None:
        return "-"
    return f"{mean:.4g}" if std is None else f"{mean:.4g} +- {std:.2g}"


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_json")
    ap.add_argument("out_dir")
    ap.add_argument("--metric", required=True)
    ap.add_argument("--x", required=True)
    args = ap.parse_args(argv[1:])
    with open(args.sweep_json) as f:
        doc = json.load(f)
    head = doc["sweep"]
    units = head["metrics"]
    keys = [a["key"] for a in head["vary"]]
    if args.metric not in units:
        print(f"plot_sweep.py: {args.metric} is not a metric", file=sys.stderr)
        return 2
    x_is_key = args.x in keys
    if not x_is_key and args.x not in units:
        print(f"plot_sweep.py: {args.x} is neither a varied key nor a metric", file=sys.stderr)
        return 2
    # The keys that split the lines: every varied key but the x axis; when x is a metric, the
    # first varied key is what moves it (e.g. a PDT time constant and the velocity it gives).
    others = [k for k in keys if k != args.x] if x_is_key else keys[1:]
    categorical = x_is_key and any(number(v) is None
                                   for a in head["vary"] if a["key"] == args.x
                                   for v in a["values"])
    categories = next((a["values"] for a in head["vary"] if a["key"] == args.x), [])

    lines = {}  # (scheme, other values) -> [(x, xerr, y, yerr, point)]
    for p in doc["points"]:
        y = p["mean"][args.metric]
        if x_is_key:
            v = p["values"][args.x]
            x, xerr = (categories.index(v), None) if categorical else (number(v), None)
        else:
            x, xerr = p["mean"][args.x], p["std"][args.x]
        label = ", ".join([p["scheme"]] + [f"{k}={p['values'][k]}" for k in others])
        lines.setdefault(label, []).append((x, xerr, y, p["std"][args.metric], p))

    fig, ax = plt.subplots(figsize=(8, 5))
    xs_drawn, ys_drawn = [], []
    for i, (label, pts) in enumerate(lines.items()):
        drawn = sorted((q for q in pts if q[0] is not None and q[2] is not None),
                       key=lambda q: q[0])
        if not drawn:
            continue
        xs_drawn += [q[0] for q in drawn]
        ys_drawn += [q[2] for q in drawn]
        ax.errorbar([q[0] for q in drawn], [q[2] for q in drawn],
                    xerr=None if x_is_key else [q[1] or 0.0 for q in drawn],
                    yerr=[q[3] or 0.0 for q in drawn], fmt="o-", color=f"C{i % 10}", capsize=3,
                    lw=1, ms=4, label=label)
    if not categorical and spans_decades(xs_drawn):
        ax.set_xscale("log")
    if spans_decades(ys_drawn):
        ax.set_yscale("log")
    x_unit = "" if x_is_key else f" [{units[args.x]}]"
    ax.set_xlabel(f"{args.x}{x_unit}" + ("" if x_is_key else " (mean of the runs)"))
    ax.set_ylabel(f"{args.metric} [{units[args.metric]}]")
    if categorical:
        ax.set_xticks(range(len(categories)))
        ax.set_xticklabels(categories)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    config = head["preset"] + (f", {head['config_file']}" if head["config_file"] else "")
    config += "".join(f", {s}" for s in head["set"])
    ax.set_title(f"flexctl sweep: {config}; {head['duration_s']:g} s per run, "
                 f"{head['seeds']} seed(s) per point, error bars +-1 std", fontsize=9)
    fig.tight_layout()
    name = f"{args.metric}_vs_{args.x}"
    os.makedirs(args.out_dir, exist_ok=True)
    fig.savefig(os.path.join(args.out_dir, name + ".png"), dpi=DPI)
    plt.close(fig)

    x_head = args.x + ("" if x_is_key else f" [{units[args.x]}]")
    columns = ["scheme"] + [k for k in keys if k != args.x]
    rows = [f"| {' | '.join(columns)} | {x_head} | {args.metric} [{units[args.metric]}] | "
            f"runs that define it |",
            "|---" * (len(columns) + 3) + "|"]
    for label, pts in lines.items():
        for x, xerr, y, yerr, p in sorted(pts, key=lambda q: (q[0] is None, q[0] or 0.0)):
            x_text = p["values"][args.x] if x_is_key else fmt(x, xerr)
            cells = [p["scheme"]] + [p["values"][k] for k in keys if k != args.x]
            rows.append(f"| {' | '.join(cells)} | {x_text} | {fmt(y, yerr)} | "
                        f"{p['n'][args.metric]}/{len(p['runs'])} |")
    with open(os.path.join(args.out_dir, name + ".md"), "w") as f:
        f.write("\n".join(rows) + "\n")
    print(f"{name}.png and {name}.md written to {args.out_dir}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
