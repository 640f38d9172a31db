#!/usr/bin/python3
"""Work-precision diagrams (issue 11): error against CPU time, log-log, one panel per realisation,
one figure per plant, one line per integrator with its points at rtol = 1e-3 .. 1e-10.

    build/bench/wiresim_work_precision docs/data/work_precision.csv
    /usr/bin/python3 scripts/plot_work_precision.py docs/data/work_precision.csv docs/img

Writes docs/img/work_precision_<plant>.png. Failed or skipped runs are left out (and listed).
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

COLOURS = {"bdf": "#0072B2", "bdf_dq": "#56B4E9", "adams": "#009E73", "erk": "#D55E00",
           "dirk": "#CC79A7"}
MARKERS = {"bdf": "o", "bdf_dq": "v", "adams": "s", "erk": "^", "dirk": "D"}
# bdf on the elastic plant uses its exact Jacobian; bdf_dq CVODE's difference quotients.
LABELS = {"bdf_dq": "bdf, difference-quotient Jacobian"}
# Panel titles per plant (the realisations each plant's rows have, in panel order).
TITLES = {
    "ideal": {
        "adaptive": "adaptive",
        "robust_filippov": "robust, Filippov",
        "robust_boundary_layer": "robust, boundary layer φ = 0.01",
        "robust_sampled_1k": "robust, sampled 1 kHz",
    },
    "elastic": {
        "adaptive": "adaptive",
        "robust_boundary_layer": "robust, boundary layer φ = 0.2 m/s, 2 rad/s",
        "robust_sampled_1k_layer": "robust, sampled 1 kHz, sat(s_k/φ)",
    },
}


def main(csv, outdir):
    data = pd.read_csv(csv)
    bad = data[data["status"] != "ok"]
    for _, row in bad.iterrows():
        print(f"left out: {row['plant']} {row['realisation']} {row['method']} "
              f"rtol {row['rtol']:g}: {row['status']}")
    data = data[data["status"] == "ok"]
    floor = 1e-14  # an error of 0 (identical to the reference) is drawn at the floor
    for plant, by_plant in data.groupby("plant"):
        titles = TITLES.get(plant, {})
        names = [r for r in titles if r in set(by_plant["realisation"])]
        fig, axes = plt.subplots(2, 2, figsize=(10, 8), squeeze=False)
        for ax, name in zip(axes.flat, names):
            part = by_plant[by_plant["realisation"] == name]
            for method, rows in part.groupby("method"):
                rows = rows.sort_values("rtol", ascending=False)
                ax.loglog(rows["error"].clip(lower=floor), rows["cpu_s"] * 1e3,
                          marker=MARKERS.get(method, "x"), color=COLOURS.get(method),
                          label=LABELS.get(method, method if plant != "elastic" or
                                           method != "bdf" else "bdf, exact Jacobian"))
                first = rows.iloc[0]
                ax.annotate(f"{first['rtol']:.0e}", (max(first["error"], floor),
                                                     first["cpu_s"] * 1e3),
                            fontsize=7, color=COLOURS.get(method),
                            textcoords="offset points", xytext=(4, 2))
            ax.set_title(titles[name])
            ax.set_xlabel("max |q − q_ref| over the run (m, rad)")
            ax.set_ylabel("CPU time per run (ms)")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
        for ax in list(axes.flat)[len(names):]:
            ax.axis("off")
        run = "10 s paper run" if plant == "ideal" else "§11 rig run (rig_scenario)"
        fig.suptitle(f"Work–precision, {plant} plant, {run}, rtol 1e-3 … 1e-10 "
                     "(label: loosest rtol)")
        fig.tight_layout()
        path = f"{outdir}/work_precision_{plant}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        print(path)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_work_precision.py DATA.csv OUTDIR")
    main(sys.argv[1], sys.argv[2])
