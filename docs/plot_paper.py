"""Draws the pictures of paper_study, one per scene, from its CSV outputs (needs matplotlib).

    python3 docs/plot_paper.py target/studies/paper_study docs

writes docs/paper_seep.png (absorbed fraction against Green-Ampt), docs/paper_float.png (submerged fraction
against Archimedes with the measured pore water) and docs/paper_climb.png (wet and saturated fronts above the
pools against the capillary model's equilibrium heights of S = 0.1 and S = 0.9, (1 - 0.1 beta) Z* and
(1 - 0.9 beta) Z*). A scene whose CSV is missing is skipped.
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def series(rows, png, title, ylabel, expected, measured):
    """Plots `expected` (a column and its label) dashed grey and each of `measured` (column, label, colour)
    against time."""
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    t = [r["time"] for r in rows]
    ax.plot(t, [r[expected[0]] for r in rows], color="0.3", ls="--", label=expected[1])
    for column, label, color in measured:
        ax.plot(t, [r[column] for r in rows], color=color, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(png)


def seep(rows, png):
    series(rows, png, "Seep: water falling onto a dry elastic porous block", "fraction of the pore volume",
           ("green_ampt", "Green-Ampt (model's u$_\\infty$)"),
           [("absorbed_fraction", "absorbed / pore volume", "tab:blue"),
            ("saturation_mean", "mean saturation (Eq. 12)", "tab:orange")])


def float_(rows, png):
    series(rows, png, "Float: a porous box (bulk 300 kg/m$^3$) dropped onto water", "fraction",
           ("archimedes_fraction", "Archimedes with the measured pore water"),
           [("submerged_fraction", "submerged fraction", "tab:blue"),
            ("saturation_mean", "mean saturation", "tab:orange")])


def climb(rows, radius, png):
    h = 4.0 * radius
    z_star = 500.0 * 0.075 * h * h / (1000.0 * 9.81 * (2.0 * radius) ** 3)
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    t = [r["time"] for r in rows]
    beta = 0.5
    ax.axhline((1.0 - 0.1 * beta) * z_star, color="tab:blue", ls="--", lw=0.8,
               label=f"model, S = 0.1: (1 - 0.1$\\beta$) Z* (Z* = {z_star:.3f} m)")
    ax.axhline((1.0 - 0.9 * beta) * z_star, color="tab:red", ls="--", lw=0.8,
               label="model, S = 0.9: (1 - 0.9$\\beta$) Z*")
    ax.plot(t, [r["wet_front"] - r["pool_level"] for r in rows], color="tab:blue", label="wet front (S > 0.1)")
    ax.plot(t, [r["saturated_front"] - r["pool_level"] for r in rows], color="tab:red",
            label="saturated front (S > 0.9)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height above the pools (m)")
    ax.set_title("Climb: capillary rise in an elastic porous block")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(png)


def main(out_dir, docs):
    config = json.load(open(os.path.join(out_dir, "config.json")))
    for name, draw in [("seep", seep), ("float", float_), ("climb", None)]:
        path = os.path.join(out_dir, f"{name}.csv")
        if not os.path.exists(path):
            continue
        png = os.path.join(docs, f"paper_{name}.png")
        rows = read(path)
        if draw is None:
            climb(rows, config["climb_radius"], png)
        else:
            draw(rows, png)
        print("wrote", png)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
