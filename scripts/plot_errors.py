#!/usr/bin/python3
"""Plot the tracking errors of a wiresim study file against time.

    /usr/bin/python3 scripts/plot_errors.py RESULTS.h5 [-o OUTDIR] [--runs ID ...]

For every run (or those given with --runs) it draws, from the run's series `t` and `e`
(q - q_d, width 6), the position errors e_x, e_y, e_z (m) and the attitude errors e_roll,
e_pitch, e_yaw (rad) in a two-row figure, as in the paper's Figs. 3 and 4, titled with the run
id, its swept values and its controller. A last figure overlays |position error| and
|attitude error| of all selected runs on log axes. The PNGs go into OUTDIR (default: the
directory of RESULTS.h5) and their paths are printed, one per line.

Needs Debian's python3-h5py, python3-numpy and python3-matplotlib (/usr/bin/python3).
Layout of the file: docs/results-format.md.
"""

import argparse
import os
import sys

import h5py
import numpy as np
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)

POSITION_LABELS = ("$e_x$", "$e_y$", "$e_z$")
ATTITUDE_LABELS = (r"$e_\mathrm{roll}$", r"$e_\mathrm{pitch}$", r"$e_\mathrm{yaw}$")


def text(value):
    """An HDF5 string (str, bytes or a numpy scalar of either) as str."""
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode("utf-8", "replace")
    return str(value)


def run_order(f):
    """Run ids in run order: the /summary table's order, else sorted by name."""
    if "summary" in f:
        return [text(x) for x in f["summary"]["id"]]
    return sorted(f["runs"].keys())


def describe(run):
    """'run-00003: loads.body_weight=800, controller.kind=robust; controller robust/filippov'."""
    params = run.get("parameters")
    parts = []
    controller = ""
    if params is not None:
        swept = params.attrs.get("swept", [])
        parts = [text(s) for s in np.atleast_1d(swept)]
        if "controller" in params:
            c = params["controller"].attrs
            kind = text(c.get("kind", ""))
            realisation = text(c.get("realisation", ""))
            controller = f"{kind}/{realisation}" if kind == "robust" else kind
    title = text(run.attrs.get("id", run.name.rsplit("/", 1)[-1]))
    if parts:
        title += ": " + ", ".join(parts)
    if controller:
        title += f"; controller {controller}"
    status = text(run.attrs.get("status", "ok"))
    if status != "ok":
        title += f" [{status}]"
    return title


def swept_pairs(run):
    """[(key, value), ...] of the run's swept keys, from parameters.attrs['swept']."""
    params = run.get("parameters")
    if params is None:
        return []
    pairs = [text(s).partition("=") for s in np.atleast_1d(params.attrs.get("swept", []))]
    return [(k, v) for k, _, v in pairs]


def errors_of(run):
    """(t, e) of a run, or None when the run has no `t` or `e` series."""
    series = run.get("series")
    if series is None or "t" not in series or "e" not in series:
        return None
    t = series["t"][()]
    e = series["e"][()]
    if e.ndim != 2 or e.shape[1] != 6 or e.shape[0] != t.shape[0]:
        return None
    return t, e


def positive(y):
    """y with non-positive values masked, for log axes."""
    y = np.asarray(y, dtype=float).copy()
    y[~(y > 0)] = np.nan
    return y


def plot_run(run_id, title, t, e, path):
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6.5), layout="constrained")
    for j, label in enumerate(POSITION_LABELS):
        top.plot(t, e[:, j], label=label, lw=1.2)
    for j, label in enumerate(ATTITUDE_LABELS):
        bottom.plot(t, e[:, 3 + j], label=label, lw=1.2)
    top.set_ylabel("position error (m)")
    bottom.set_ylabel("attitude error (rad)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", ncol=3, fontsize="small")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    fig.suptitle(title, fontsize="medium")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_overlay(curves, legend_title, title, path):
    """Norms of the position and attitude errors of every run on log axes, legend below."""
    fig = plt.figure(figsize=(9, 8 + 0.12 * len(curves)), layout="constrained")
    rows = fig.add_gridspec(3, 1, height_ratios=[3, 3, 0.25 + 0.18 * ((len(curves) + 1) // 2)])
    top = fig.add_subplot(rows[0])
    bottom = fig.add_subplot(rows[1], sharex=top)
    legend_area = fig.add_subplot(rows[2])
    legend_area.axis("off")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, t, e) in enumerate(curves):
        # Past the colour cycle, change the line style so that no two runs look alike.
        style = dict(color=colours[i % len(colours)], lw=1.0,
                     ls=("-", "--", ":", "-.")[(i // len(colours)) % 4], label=label)
        top.semilogy(t, positive(np.linalg.norm(e[:, :3], axis=1)), **style)
        bottom.semilogy(t, positive(np.linalg.norm(e[:, 3:], axis=1)), **style)
    top.set_ylabel("|position error| (m)")
    bottom.set_ylabel("|attitude error| (rad)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = top.get_legend_handles_labels()
    legend_area.legend(handles, labels, title=legend_title, loc="upper center", ncol=2,
                       fontsize="small", title_fontsize="small", frameon=False)
    fig.suptitle(title, fontsize="medium")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", help="a wiresim study file (HDF5)")
    parser.add_argument("-o", "--outdir", help="where to write the PNGs (default: beside RESULTS)")
    parser.add_argument("--runs", nargs="+", metavar="ID", help="only these runs (e.g. run-00003)")
    args = parser.parse_args(argv)

    outdir = args.outdir or os.path.dirname(os.path.abspath(args.results))
    os.makedirs(outdir, exist_ok=True)
    stem = os.path.splitext(os.path.basename(args.results))[0]
    written = []
    with h5py.File(args.results, "r") as f:
        if "runs" not in f:
            sys.exit(f"{args.results}: no /runs group: not a wiresim study file")
        ids = run_order(f)
        if args.runs:
            missing = [r for r in args.runs if r not in f["runs"]]
            if missing:
                sys.exit(f"{args.results}: no run(s) {', '.join(missing)}")
            ids = args.runs
        curves = []
        all_pairs = []
        for run_id in ids:
            run = f["runs"][run_id]
            te = errors_of(run)
            if te is None:
                print(f"{run_id}: no series 't' and 'e' (width 6); skipped", file=sys.stderr)
                continue
            title = describe(run)
            path = os.path.join(outdir, f"{stem}-{run_id}-errors.png")
            plot_run(run_id, title, te[0], te[1], path)
            written.append(path)
            all_pairs.append(swept_pairs(run))
            curves.append((run_id, te[0], te[1]))
        # Label the overlay with the swept keys whose values differ among the plotted runs.
        keys = [k for k, _ in all_pairs[0]] if all_pairs else []
        varying = [k for k in keys
                   if len({dict(p).get(k) for p in all_pairs}) > 1]
        legend_keys = varying
        curves = [(rid + (": " + ", ".join(dict(p)[k] for k in varying) if varying else ""), t, e)
                  for (rid, t, e), p in zip(curves, all_pairs)]
        if curves:
            path = os.path.join(outdir, f"{stem}-errors-overlay.png")
            legend_title = "run: " + ", ".join(legend_keys) if legend_keys else "run"
            plot_overlay(curves, legend_title, f"{stem}: tracking error norms", path)
            written.append(path)
    for path in written:
        print(path)
    return 0 if written else 1


if __name__ == "__main__":
    sys.exit(main())
