"""Draws the README picture of dam_study from its CSV outputs (needs matplotlib).

    python3 docs/plot_dam.py target/studies/dam_study docs/dam_study.png
"""
import csv
import glob
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def main(out_dir, png):
    line = rows(f"{out_dir}/phreatic_line.csv")
    saturation = rows(sorted(glob.glob(f"{out_dir}/saturation_*.csv"))[0])
    x = [float(r["x"]) for r in saturation]
    y = [float(r["y"]) for r in saturation]
    s = [min(max(float(r["saturation"]), 0.0), 1.0) for r in saturation]
    fig, ax = plt.subplots(figsize=(10, 3.6), dpi=110)
    points = ax.scatter(x, y, c=s, cmap="YlOrRd", vmin=0, vmax=1, s=4, linewidths=0)
    fig.colorbar(points, ax=ax, label="solid saturation (Eq. 12)", pad=0.01)

    def curve(key):
        pts = [(float(r["x"]), float(r[key])) for r in line if r[key] not in ("", "NaN", "nan")]
        return [p[0] for p in pts], [p[1] for p in pts]

    ax.plot(*curve("casagrande_y"), color="0.2", lw=1.6, ls="--", label="Casagrande")
    ax.plot(*curve("measured_y"), color="tab:blue", lw=1.6, label="measured (saturation 0.5)")
    ax.set_xlabel("x from the upstream toe (m)")
    ax.set_ylabel("height (m)")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("dam_study: steady seepage through a porous earth dam")
    fig.tight_layout()
    fig.savefig(png)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
