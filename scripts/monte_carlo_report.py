#!/usr/bin/python3
"""Report of a Monte Carlo study file (docs/monte-carlo.md): per sweep point the limits with
their intervals and the error quantiles (/monte_carlo/statistics), then a paired comparison of
two sweep points on the samples that both finished ok, the run times, and what the failed
runs' draws look like beside the ok runs'.

    /usr/bin/python3 scripts/monte_carlo_report.py results/monte_carlo.h5

Needs Debian's python3-h5py and python3-numpy (/usr/bin/python3).
"""

import sys

import h5py
import numpy as np


def text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def main(path):
    with h5py.File(path, "r") as f:
        mc = f["monte_carlo"]
        stats = mc["statistics"][()]
        names = stats.dtype.names
        runs = mc["runs"][()]
        draws = mc["draws"][()]
        keys = [text(k) for k in mc.attrs["keys"]]
        summary = f["summary"][()]
        n = int(mc.attrs["samples"])
        print(f"{path}: {len(summary)} runs, {int(mc.attrs['points'])} points x {n} samples, "
              f"seed {int(mc.attrs['seed'])}, confidence {float(mc.attrs['confidence'])}")
        limits = [c[: -len("_broken")] for c in names if c.endswith("_broken")]
        errors = [c[: -len("_mean")] for c in names if c.endswith("_mean")]
        for row in stats:
            print(f"\npoint {row['point']} {text(row['swept'])}: {row['samples']} samples, "
                  f"{row['invalid']} invalid, {row['ok']} ok, {row['failed']} failed")
            print(f"  {'limit':12s} {'k/n':>9s} {'p':>7s}  {'Wilson 95 %':18s} {'Clopper-Pearson':18s}")
            for l in limits:
                print(f"  {l:12s} {row[l + '_broken']:>4d}/{row[l + '_runs']:<4d} "
                      f"{row[l + '_fraction']:7.4f}  [{row[l + '_wilson_lower']:.4f}, "
                      f"{row[l + '_wilson_upper']:.4f}]   [{row[l + '_cp_lower']:.4f}, "
                      f"{row[l + '_cp_upper']:.4f}]")
            print(f"  {'error':14s} {'mean':>10s} {'q05':>10s} {'q50':>10s} {'q95':>10s} {'max':>10s}")
            for e in errors:
                print(f"  {e:14s} {row[e + '_mean']:10.3e} {row[e + '_q05']:10.3e} "
                      f"{row[e + '_q50']:10.3e} {row[e + '_q95']:10.3e} {row[e + '_max']:10.3e}")

        status = np.array([text(s) for s in summary["status"]])
        wall = summary["wall_time"]
        ran = status != "invalid"
        print(f"\nrun wall time (simulated runs): total {wall[ran].sum():.1f} s, "
              f"mean {wall[ran].mean() * 1e3:.0f} ms, median {np.median(wall[ran]) * 1e3:.0f} ms, "
              f"max {wall[ran].max() * 1e3:.0f} ms")
        for p in range(int(mc.attrs["points"])):
            sel = (runs["point"] == p) & ran
            print(f"  point {p}: mean {wall[sel].mean() * 1e3:.0f} ms, "
                  f"median {np.median(wall[sel]) * 1e3:.0f} ms over {sel.sum()} runs")
        statuses = {}
        for p in range(int(mc.attrs["points"])):
            sel = runs["point"] == p
            u, c = np.unique(status[sel], return_counts=True)
            statuses[p] = dict(zip(u, c))
            print(f"  point {p} status counts: {statuses[p]}")

        if int(mc.attrs["points"]) == 2:
            a = np.arange(n)
            b = n + a
            both = (status[a] == "ok") & (status[b] == "ok")
            print(f"\npaired comparison, point 1 minus point 0, on the {both.sum()} samples "
                  f"where both finished ok:")
            for e in ("rms_position", "max_position", "rms_attitude", "max_attitude"):
                d = summary[e][b][both] - summary[e][a][both]
                r = summary[e][b][both] / summary[e][a][both]
                print(f"  {e:13s} point 1 lower in {np.sum(d < 0):4d}/{both.sum()}; "
                      f"median ratio {np.median(r):.4f} (q05 {np.quantile(r, 0.05):.4f}, "
                      f"q95 {np.quantile(r, 0.95):.4f})")
            only = {
                "0 ok, 1 not": np.sum((status[a] == "ok") & (status[b] != "ok") & (status[b] != "invalid")),
                "1 ok, 0 not": np.sum((status[b] == "ok") & (status[a] != "ok") & (status[a] != "invalid")),
                "both not ok": np.sum((status[a] != "ok") & (status[b] != "ok") & (status[a] != "invalid")),
            }
            print(f"  discordant outcomes: {only}")

        for p in range(int(mc.attrs["points"])):
            at = runs["point"] == p
            bad = at & ran & (status != "ok")
            good = at & (status == "ok")
            if not bad.any():
                continue
            print(f"\npoint {p}: mean draws of the {bad.sum()} simulated runs that did not finish "
                  f"ok, beside the {good.sum()} that did:")
            for k, name in enumerate(keys):
                print(f"  {name:46s} not ok {draws[bad, k].mean():10.4g}   ok {draws[good, k].mean():10.4g}")
            for k, name in enumerate(keys):
                if name not in ("body.mass", "loads.level", "loads.body_weight"):
                    continue
                edges = np.quantile(draws[at & ran, k], [0, 0.25, 0.5, 0.75, 1])
                cells = []
                for lo, hi in zip(edges[:-1], edges[1:]):
                    sel = at & ran & (draws[:, k] >= lo) & (draws[:, k] <= hi)
                    cells.append(f"[{lo:.3g}, {hi:.3g}]: {np.sum(sel & (status != 'ok'))}/{sel.sum()}")
                print(f"  not ok by quartile of {name}: " + "; ".join(cells))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
