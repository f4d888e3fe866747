"""Draws the README picture of sphere_study from its CSV outputs (needs matplotlib).

    python3 docs/plot_spheres.py target/studies/sphere_study docs/sphere_study.png
"""
import csv
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(out_dir, png):
    with open(f"{out_dir}/trajectories.csv") as f:
        rows = list(csv.DictReader(f))
    with open(f"{out_dir}/config.json") as f:
        config = json.load(f)
    spheres = config["spheres"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.8), dpi=110)
    colors = ["tab:blue", "tab:orange", "tab:red"]
    for k, s in enumerate(spheres):
        mine = [r for r in rows if int(float(r["sphere"])) == k]
        t = [float(r["time"]) for r in mine]
        z = [float(r["center_height"]) for r in mine]
        label = f"ρ_s = {s['solid_density']}, φ = {s['porosity']}"
        ax.plot(t, z, color=colors[k % 3], label=label)
        if s["solid_density"] < 1000.0:
            f = [float(r["submerged_fraction"]) for r in mine]
            bx.plot(t, f, color=colors[k % 3], label=f"measured ({label})")
            expected = s["solid_density"] / 1000.0
            bx.axhspan(expected - 0.04, expected + 0.04, color="0.85", label="ρ_s/ρ_f ± 0.04")
            bx.axhline(expected, color="0.3", ls="--", lw=1)
    first = [r for r in rows if int(float(r["sphere"])) == 0]
    ax.plot(
        [float(r["time"]) for r in first],
        [float(r["surface"]) for r in first],
        color="0.4",
        lw=1,
        label="water surface",
    )
    ax.axhline(spheres[0]["radius"], color="0.6", ls=":", lw=1, label="centre of a sphere on the floor")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("centre height (m)")
    ax.legend(fontsize=7, loc="center right")
    bx.set_xlabel("time (s)")
    bx.set_ylabel("submerged fraction of the floater")
    bx.set_ylim(0.5, 1.05)
    bx.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(png)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
