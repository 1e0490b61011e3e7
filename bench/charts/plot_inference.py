#!/usr/bin/python3
"""Plots bench/results/inference.csv (from infer_accuracy_bench) into inference.png next to it:
precision and recall of the inferred breaks against the true ones (after the run, and right
after frame 1, where the synthetic pieces part), by threshold, a line per noise level, a column per
scene; the stretch-only rule (no noise) in grey. Debian matplotlib."""
import csv
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "bench/results"
with open(f"{out}/inference.csv") as f:
    rs = list(csv.DictReader(f))
scenes = list(dict.fromkeys(r["scene"] for r in rs))
noises = sorted({float(r["noise_h"]) for r in rs})
colors = plt.cm.viridis([i / max(1, len(noises) - 1) for i in range(len(noises))])

ROWS = [("precision", "precision"), ("recall", "recall after the run"),
        ("recall_first", "recall after frame 1 (bonds broken by then)")]
fig, axes = plt.subplots(len(ROWS), len(scenes), figsize=(4.2 * len(scenes), 9.5), sharex=True, sharey="row")
for col, scene in enumerate(scenes):
    by = defaultdict(list)
    for r in rs:
        if r["scene"] == scene:
            by[(r["method"], float(r["noise_h"]))].append(r)
    for row, (key, label) in enumerate(ROWS):
        ax = axes[row][col]
        for (method, noise), lst in sorted(by.items()):
            lst.sort(key=lambda r: float(r["threshold"]))
            xs = [float(r["threshold"]) for r in lst]
            ys = [float(r[key]) for r in lst]
            if method == "residual":
                ax.plot(xs, ys, "o-", color=colors[noises.index(noise)], label=f"noise {noise:g} h")
            elif noise == 0:
                ax.plot(xs, ys, "x--", color="grey", label="stretch only, no noise")
        ax.set_xscale("log")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        if row == 0:
            ax.set_title(f"{scene} ({lst[0]['true_breaks']} true breaks)", fontsize=10)
        if row == len(ROWS) - 1:
            ax.set_xlabel("threshold S (strain, relative to the rest length)")
        if col == 0:
            ax.set_ylabel(label)
axes[len(ROWS) - 1][0].legend(fontsize=7, loc="lower left")
fig.suptitle("Break inference from positions only: inferred against true breaks (residual + two-sided strain)",
             fontsize=10)
fig.tight_layout()
fig.savefig(f"{out}/inference.png", dpi=110)
print("chart in", f"{out}/inference.png")
