#!/usr/bin/python3
"""Plots bench/results/*.csv (from accuracy_bench) into PNGs next to them. Debian matplotlib."""
import csv
import os
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "bench/results"


def rows(name):
    with open(f"{out}/{name}.csv") as f:
        return [r for r in csv.DictReader(f)]


def num(r, k):
    v = r.get(k, "")
    return float(v) if v not in ("", None) else float("nan")


STYLE = {"particle": ("tab:blue", "o"), "component": ("tab:orange", "s"), "translation": ("tab:green", "^"),
         "truth": ("black", "x")}


VDB = {"vdb:0.5:1.0": "tab:red", "vdb:0.333:0.8": "tab:purple", "vdb:0.25:0.6": "tab:brown"}


def style(m):
    return STYLE.get(m, (VDB.get(m, "tab:red"), "D"))


def group(rs, key):
    """Rows grouped by key(row), in first-seen order."""
    by = defaultdict(list)
    for r in rs:
        by[key(r)].append(r)
    return by


def by_method(rs):
    return group(rs, lambda r: r["method"])


def method_panels(mode, xkey, panels, xlabel, title, png):
    """Two side-by-side panels of one CSV, a line per method: panels = [(ykey, ylabel), ...]."""
    fig, axes = plt.subplots(1, len(panels), figsize=(11, 4.5))
    for m, lst in by_method(rows(mode)).items():
        c, mk = style(m)
        for ax, (ykey, _) in zip(axes, panels):
            ax.plot([num(r, xkey) for r in lst], [num(r, ykey) for r in lst], marker=mk, color=c, label=m)
    for ax, (_, ylabel) in zip(axes, panels):
        ax.set_ylabel(ylabel)
        ax.set_xlabel(xlabel)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(f"{out}/{png}", dpi=110)


def cpu(r):
    """CPU ms per frame where the CSV has it (steadier on a loaded machine), else wall ms."""
    v = num(r, "cpu_ms")
    return v if v == v else num(r, "ms")


# 1. Speed against accuracy: the two ground-truth scenes and the simulated glass plate.
glass = [r for r in rows("glass") if r["frame"] == "-1"] if os.path.exists(f"{out}/glass.csv") else []
panels = [("fragmented-block", rows("speed")), ("hinged", rows("speed"))]
if glass:
    panels.append(("glass-plate", glass))
fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 5))
for ax, (scene, table) in zip(axes, panels):
    rs = [r for r in table if r["scene"] == scene and r["method"] != "truth"]
    floor = 1e-8
    for m, lst in by_method(rs).items():
        c, mk = style(m)
        xs = [cpu(r) for r in lst]
        ys = [max(floor, 0.5 * (num(r, "to_truth_mean_h") + num(r, "from_truth_mean_h"))) for r in lst]
        ax.plot(xs, ys, marker=mk, color=c, label=m, linestyle="-" if m.startswith("vdb") else ":")
        for r, x, y in zip(lst, xs, ys):
            lab = f"{r['particles']}p"
            if r["cracks"]:
                lab += f" {r['cracks_open']}/{r['cracks']}"
            if r.get("reference") == "particle" and m == "particle":
                lab += " (the reference)"
            ax.annotate(lab, (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("CPU ms per frame (1 thread)")
    if scene == "glass-plate":
        ax.set_ylabel("mean distance to the per-particle surface, both ways [h]")
        ax.set_title("glass plate, simulated (no truth; labels: particles, crack sites open/total)", fontsize=9)
    else:
        ax.set_ylabel("mean distance to ground truth, both ways [h]")
        ax.set_title(f"{scene} (labels: particles, cracks open/total)", fontsize=9)
    ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(f"{out}/speed_accuracy.png", dpi=110)

# 1b. Per-frame cost against particle count (fragments), 1 and 2 threads.
if os.path.exists(f"{out}/scale.csv"):
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for (m, th), lst in sorted(group(rows("scale"), lambda r: (r["method"], r["threads"])).items()):
        c, mk = style(m)
        lst.sort(key=lambda r: num(r, "particles"))
        ax.plot([num(r, "particles") for r in lst], [num(r, "ms") for r in lst], marker=mk, color=c,
                linestyle="-" if th == "1" else "--", label=f"{m}, {th} thread{'s' if th != '1' else ''}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("particles (fragments scene)")
    ax.set_ylabel("wall ms per frame")
    ax.set_title("Per-frame cost against size (solid: 1 thread, dashed: 2 threads)", fontsize=9)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(f"{out}/scale.png", dpi=110)

# 2a. Rotation error against position noise.
method_panels("noise", "noise_h",
              [("rotation_error_deg", "mean rotation error [deg] (worst frame)"),
               ("vertex_rms_h", "vertex error RMS [h] (worst frame)")],
              "position noise sigma [h]",
              "Stability: rotation jitter and vertex error against position noise (fragments)", "noise.png")

# 2b. Vertex jump around a component split.
fig, ax = plt.subplots(figsize=(7, 4.5))
for m, lst in by_method(rows("split")).items():
    c, mk = style(m)
    ax.plot([int(r["frame"]) for r in lst], [num(r, "jump_ratio") for r in lst], marker=mk, color=c, label=m)
ax.axvline(8, color="grey", linestyle="--", label="bridge breaks")
ax.set_xlabel("frame")
ax.set_ylabel("largest vertex jump / largest particle jump")
ax.set_title("Popping around a component split (hinge, bridge breaks at frame 8)")
ax.legend()
fig.tight_layout()
fig.savefig(f"{out}/split.png", dpi=110)

# 2c. Self-intersections and stretch against non-rigid twist.
method_panels("ductile", "twist_rad",
              [("self_intersections", "self-intersecting triangle pairs (summed over frames)"),
               ("stretch", "largest edge stretch |l/L - 1|")],
              "twist over the block's height [rad]",
              "Non-rigid (ductile) motion: what the rigid-piece model costs", "ductile.png")

# 3a. Particles against error and time.
rs = rows("particles")
fig, ax = plt.subplots(figsize=(7, 4.5))
ps = [num(r, "particles") for r in rs]
ax.plot(ps, [num(r, "crack_rms") for r in rs], "o-", label="crack position error RMS (block = 1)")
ax.plot(ps, [num(r, "crack_max") for r in rs], "s--", label="crack position error max")
ax.set_xscale("log")
ax.set_yscale("log")
ax.set_xlabel("particles")
ax.set_ylabel("rest-space distance of fracture vertices to the true plane")
ax2 = ax.twinx()
ax2.plot(ps, [num(r, "ms_per_frame") for r in rs], "^-", color="tab:red", label="ms per frame")
ax2.set_yscale("log")
ax2.set_ylabel("ms per frame", color="tab:red")
ax.legend(loc="lower left", fontsize=8)
ax.set_title("Model no more than a scene needs: particles against error and time")
fig.tight_layout()
fig.savefig(f"{out}/particles.png", dpi=110)

# 3b. F3 set 1 against set 2; 3c. active set against all tets.
fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
for s, lst in group(rows("f3"), lambda r: r["f3"]).items():
    axes[0].plot([int(r["frame"]) for r in lst], [int(r["triangles"]) for r in lst], marker="o", label=f"{s} triangles")
axes[0].set_xlabel("frame")
axes[0].set_ylabel("triangles")
axes[0].set_title("F3 set 1 against set 2 (block in 40 fragments)")
axes[0].legend()
fr = [r for r in rows("frames") if r["method"] == "particle"]
axes[1].plot([int(r["frame"]) for r in fr], [int(r["active_tets"]) for r in fr], "o-", label="active tets (broken edge or boundary face)")
axes[1].plot([int(r["frame"]) for r in fr], [int(r["total_tets"]) for r in fr], "k--", label="all tets")
axes[1].plot([int(r["frame"]) for r in fr], [int(r["tets_rederived"] or 0) for r in fr], "s-", label="tets re-derived this frame")
axes[1].set_yscale("symlog", linthresh=10)
axes[1].set_xlabel("frame")
axes[1].set_title("Per-frame work: active set against all tets (fragments, break at 4)")
axes[1].legend(fontsize=8)
fig.tight_layout()
fig.savefig(f"{out}/model.png", dpi=110)
print("charts in", out)
