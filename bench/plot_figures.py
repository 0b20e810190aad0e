#!/usr/bin/env python3
"""Draws the paper's Fig. 3 and Fig. 4 from the CSV that `radalign simulate --csv DIR` writes.

usage: plot_figures.py DIR   (reads DIR/fig3.csv, DIR/fig4.csv; writes DIR/fig3.png, DIR/fig4.png)
"""
import csv
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display on a server
import matplotlib.pyplot as plt


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def fig3(rows, out, target):
    series = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["target_id"] != target:
            continue
        for key in ("time_s", "range_m", "sin_phi_b", "sin_phi_h"):
            series[r["kind"]][key].append(float(r[key]))
    true = series["true"]
    by_time = {t: i for i, t in enumerate(true["time_s"])}
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    labels = {"range_m": "R, m", "sin_phi_b": "sin φ_B", "sin_phi_h": "sin φ_H"}
    for row, key in enumerate(labels):
        ax, err = axes[row]
        ax.plot(series["measured"]["time_s"], series["measured"][key], ".", ms=1.5,
                color="0.6", label="measured")
        ax.plot(series["smoothed"]["time_s"], series["smoothed"][key], "-", lw=1.2,
                color="C0", label="smoothed")
        ax.plot(true["time_s"], true[key], "--", lw=1.0, color="C3", label="true")
        ax.set_ylabel(labels[key])
        # The errors are invisible at the scale of the values, so show them beside.
        for kind, style, color in (("measured", ".", "0.6"), ("smoothed", "-", "C0")):
            t = series[kind]["time_s"]
            e = [v - true[key][by_time[ti]] for ti, v in zip(t, series[kind][key])]
            err.plot(t, e, style, ms=1.5, lw=1.0, color=color, label=kind)
        err.axhline(0.0, color="C3", lw=0.8, ls="--")
        err.set_ylabel("error in " + labels[key])
    axes[0][0].legend(loc="best", fontsize=8)
    axes[0][1].legend(loc="best", fontsize=8)
    axes[2][0].set_xlabel("time, s")
    axes[2][1].set_xlabel("time, s")
    fig.suptitle(f"Fig. 3: target {target}, measured, smoothed and true (run 0)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def fig4(rows, out):
    t = [float(r["time_s"]) for r in rows]
    fig, ax = plt.subplots(figsize=(8, 5))
    for color, key, name in (("C0", "eps", "Δε"), ("C1", "tau", "Δτ"), ("C2", "beta", "Δβ_a")):
        ax.plot(t, [float(r[f"rms_{key}_arcsec"]) for r in rows], "o-", color=color, ms=3,
                label=f"RMS error {name}")
        ax.plot(t, [float(r[f"crlb_{key}_arcsec"]) for r in rows], "--", color=color,
                label=f"CRLB {name}")
    ax.set_yscale("log")
    ax.set_xlabel("tracking time, s")
    ax.set_ylabel("arcsec")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("Fig. 4: RMS error of the bias estimates over Monte Carlo runs")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main():
    if len(sys.argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    d = Path(sys.argv[1])
    rows3 = read(d / "fig3.csv")
    fig3(rows3, d / "fig3.png", rows3[0]["target_id"])
    fig4(read(d / "fig4.csv"), d / "fig4.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
