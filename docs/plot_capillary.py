"""Draws the README picture of capillary_study from its CSV outputs (needs matplotlib).

    python3 docs/plot_capillary.py target/studies/capillary_study docs/capillary_study.png
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def main(out_dir, png):
    front = read(f"{out_dir}/front.csv")
    rise = read(f"{out_dir}/rise.csv")
    cases = sorted({(r["adhesion"], r["falloff"]) for r in front})
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.8), dpi=110)
    colors = {0.0: "0.4", 250.0: "tab:blue", 500.0: "tab:orange", 1000.0: "tab:red"}
    for a, b in cases:
        mine = [r for r in front if r["adhesion"] == a and r["falloff"] == b]
        t = [r["time"] for r in mine]
        color = colors.get(a, "tab:green")
        ls = "-" if b == 0.5 else "--"
        ax.plot(t, [1e3 * (r["wet_height"] - r["water_level"]) for r in mine], color=color, ls=ls, lw=1.2,
                label=f"wet, α₀ = {a:g}, β = {b:g}")
        ax.plot(t, [1e3 * (r["saturated_height"] - r["water_level"]) for r in mine], color=color, ls=ls, lw=0.6)
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height above the outer water level (mm)")
    ax.set_title("wet (thick) and saturated (thin) fronts", fontsize=9)
    ax.legend(fontsize=6, loc="lower right", ncol=2)
    for b, marker in ((0.5, "o"), (1.0, "s")):
        mine = sorted((r for r in rise if r["falloff"] == b or r["adhesion"] == 0.0), key=lambda r: r["adhesion"])
        x = [r["adhesion"] for r in mine]
        bx.plot(x, [1e3 * (r["wet_height"] - r["water_level"]) for r in mine], marker=marker, color="tab:blue",
                ls="-" if b == 0.5 else "--", label=f"wet height, β = {b:g}")
        bx.plot(x, [1e3 * (r["saturated_height"] - r["water_level"]) for r in mine], marker=marker,
                color="tab:orange", ls="-" if b == 0.5 else "--", label=f"saturated height, β = {b:g}")
    x = sorted({r["adhesion"] for r in rise})
    per = max(r["predicted_rise"] / r["adhesion"] for r in rise if r["adhesion"] > 0)
    bx.plot(x, [1e3 * per * a for a in x], color="0.3", lw=1, label="model Z* = α₀ M₂/(d ρ g V_f)")
    bx.plot(x, [0.5e3 * per * a for a in x], color="0.6", lw=1, ls=":", label="(1 − β) Z*, β = 0.5")
    bx.set_xlabel("adhesion α₀ (N/m)")
    bx.set_ylabel("final height above the outer level (mm)")
    bx.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(png)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
