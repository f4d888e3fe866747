"""Draws the README picture of tradeoff_study from its tradeoff.csv (needs matplotlib): error against wall time per
case, the Pareto front joined.

    python3 docs/plot_tradeoff.py target/studies/tradeoff_study/tradeoff.csv docs/tradeoff_study.png
"""
import csv
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402

LABELS = {
    "water_column": "water column: hydrostatic RMS / ρgL",
    "darcy_column": "Darcy column: |u − u∞| / u∞",
    "dam": "dam: Casagrande RMS / H",
}


def main(path, png):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    cases = [c for c in LABELS if any(r["case"] == c for r in rows)]
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.6), dpi=110)
    for ax, case in zip(axes, cases):
        mine = [r for r in rows if r["case"] == case]
        unstable = 0
        for r in mine:
            t, e = float(r["wall_s"]), float(r["error"])
            if not math.isfinite(e) or r["stable"] not in ("1.0", "true", "1"):
                unstable += 1
                continue
            on_front = r["pareto"] == "true"
            ax.plot(t, e, "o", color="tab:blue" if on_front else "0.65", ms=5 if on_front else 4)
            if on_front:
                label = f"r {float(r['particle_radius']) * 1e3:g} mm, Δt {float(r['dt']) * 1e3:g} ms,"
                label += f"\np-tol {float(r['pressure_tolerance']):g}, cg {float(r['cg_tolerance']):g}"
                ax.annotate(label, (t, e), fontsize=5, xytext=(4, 0), textcoords="offset points")
        front = sorted(
            (float(r["wall_s"]), float(r["error"])) for r in mine if r["pareto"] == "true"
        )
        if front:
            ax.plot(*zip(*front), "-", color="tab:blue", lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("error")
        title = LABELS[case] + (f" ({unstable} unstable run(s) not shown)" if unstable else "")
        ax.set_title(title, fontsize=7)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.tick_params(axis="y", which="both", labelsize=6)
        ax.legend(fontsize=6, loc="upper right")
        ax.margins(x=0.35, y=0.15)
    fig.tight_layout()
    fig.savefig(png)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
