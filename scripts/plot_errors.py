#!/usr/bin/python3
"""Plot the tracking errors of the runs in a wiresim study file (HDF5).

    /usr/bin/python3 scripts/plot_errors.py RESULTS.h5 [-o OUTDIR] [--runs ID ...]

For every run with a tracking-error series `e` (docs/results-format.md), writes
STEM-RUN-errors.png: the position errors e_x, e_y, e_z (m) and the attitude errors (rad)
against time, with a dashed line at the first physical limit the run broke. Also writes
STEM-errors-overlay.png: the norms |e_pos| (m) and |e_att| (rad) of every run on log axes, one
column per controller, one colour per combination of the other swept values (the same colour
in every column), a marker where a run first broke a limit (a wire would push, a trolley left
its travel) and a cross where a failed run ended. The PNGs go into OUTDIR (default: the
directory of RESULTS.h5) and their paths are printed, one per line.

Needs Debian's python3-h5py, python3-numpy, python3-pandas and python3-matplotlib
(/usr/bin/python3). Layout of the file: docs/results-format.md.
"""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import wiresim_plotting as wp  # noqa: E402
import wiresim_results as wr  # noqa: E402

POSITION_LABELS = ("$e_x$", "$e_y$", "$e_z$")
ATTITUDE_LABELS = (r"$e_\mathrm{roll}$", r"$e_\mathrm{pitch}$", r"$e_\mathrm{yaw}$")
CONTROLLER_KEYS = ("controller.kind", "controller.sgn")
LIMIT_KINDS = ("wire_push", "trolley_limit")


def errors_of(run):
    """(t, e) of a run, or None when the run has no `t` or `e` series of width 6."""
    if "e" not in run.channels:
        return None
    s = run.series("e")
    if s.values.ndim != 2 or s.width != 6 or s.values.shape[0] != s.t.shape[0]:
        return None
    return s.t, s.values


def first_limit(run):
    """(t, text) of the first event at which the run broke a limit, or None."""
    if not run.limits_broken:
        return None
    ev = run.events()
    ev = ev[ev["kind"].isin(LIMIT_KINDS)]
    if len(ev):
        row = ev.iloc[0]
        what = "pushes" if row["kind"] == "wire_push" else "leaves its travel"
        return float(row["t"]), f"{row['label']} {what} at t = {row['t']:.3g} s"
    a = run.attrs
    if "wires_pulling" in a and not a["wires_pulling"]:  # no event recorded: the summary's time
        t = float(a["min_tension_time"])
        return t, f"wire {int(a['min_tension_wire']) + 1} pushes at t = {t:.3g} s"
    return None


def run_title(run):
    """(first line, details): 'run-00003: robust/filippov [chattering]', the swept values."""
    first = f"{run.id}: {run.controller}"
    if run.status != "ok":
        first += f" [{run.status}]"
    details = ", ".join(f"{k}={v}" for k, v in run.swept.items() if k not in CONTROLLER_KEYS)
    if run.limits_broken:
        details += ("; " if details else "") + "limits broken: " + ", ".join(run.limits_broken)
    return first, details


def positive(y):
    """y with non-positive values masked, for log axes."""
    y = np.asarray(y, dtype=float).copy()
    y[~(y > 0)] = np.nan
    return y


def run_figure(run):
    """The figure of one run's position and attitude errors."""
    te = errors_of(run)
    if te is None:
        raise wr.ResultsError(f"{run.id}: no series 't' and 'e' (width 6)")
    t, e = te
    labels = list(POSITION_LABELS) + list(ATTITUDE_LABELS)
    limit = first_limit(run)
    if limit:
        labels.append(f"first limit broken: {limit[1]}")
    fig, axes, legend_ax = wp.grid_with_legend(7.5, 6.5, 2, 1, labels, legend_title="error")
    top, bottom = axes[0][0], axes[1][0]
    colours = wp.distinct_colours(6)
    lines = []
    for j, label in enumerate(POSITION_LABELS):
        lines += top.plot(t, e[:, j], label=label, lw=1.2, color=colours[j])
    for j, label in enumerate(ATTITUDE_LABELS):
        lines += bottom.plot(t, e[:, 3 + j], label=label, lw=1.2, color=colours[3 + j])
    top.set_ylabel(wp.axis_label("position error", "m"))
    bottom.set_ylabel(wp.axis_label("attitude error", "rad"))
    for ax in (top, bottom):
        ax.set_xlabel(wp.axis_label("time", "s"))
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
        if limit:
            marker = ax.axvline(limit[0], color="0.3", ls="--", lw=1.0, label="_limit")
    if limit:
        lines.append(marker)
    wp.put_legend(legend_ax, lines, labels, title="error")
    wp.title(fig, *run_title(run))
    return fig


def facet_of(run, swept_keys):
    """The controller column a run goes into: its swept controller values, else its kind."""
    values = [run.swept[k] for k in CONTROLLER_KEYS if k in swept_keys and k in run.swept]
    return "/".join(values) if values else run.controller


def overlay_figure(res, ids, stem):
    """Error norms of the runs `ids` on log axes, one column per controller (see __doc__)."""
    runs = [r for r in (res[i] for i in ids) if errors_of(r) is not None]
    if not runs:
        raise wr.ResultsError(f"{res.path}: no run has the series 'e'")
    swept = res.swept_keys
    facets = list(dict.fromkeys(facet_of(r, swept) for r in runs))
    others = [k for k in swept if k not in CONTROLLER_KEYS
              and len({r.swept.get(k) for r in runs}) > 1]
    combo = {r.id: tuple(r.swept.get(k, "") for k in others) for r in runs}
    combos = list(dict.fromkeys(combo[r.id] for r in runs))
    by_facet = {f: [r for r in runs if facet_of(r, swept) == f] for f in facets}
    # One colour per combination, the same in every column; should a column hold the same
    # combination twice (a sweep this cannot tell apart), every run gets its own colour.
    per_run = any(len({combo[r.id] for r in rs}) < len(rs) for rs in by_facet.values())
    if per_run:
        keys = [r.id for r in runs]
        names = [f"{r.id}: " + ", ".join(f"{k}={v}" for k, v in r.swept.items()) for r in runs]
    else:
        keys = combos
        names = [", ".join(c) or "one run per controller" for c in combos]
    colour = dict(zip(keys, wp.distinct_colours(len(keys))))
    broke = [r for r in runs if r.limits_broken]
    failed = [r for r in runs if r.status != "ok"]
    labels = list(names) + ([wp.LIMIT_LABEL] if broke else []) + (
        [wp.FAILED_LABEL] if failed else [])
    ncols = len(facets)
    fig, axes, legend_ax = wp.grid_with_legend(
        min(4.2 * ncols, 16.0), 7.0, 2, ncols, labels,
        legend_title=("run" if per_run else ", ".join(others) or None), sharey=True)
    handles = {}
    for c, f in enumerate(facets):
        top, bottom = axes[0][c], axes[1][c]
        for r in by_facet[f]:
            t, e = errors_of(r)
            key = r.id if per_run else combo[r.id]
            style = dict(color=colour[key], lw=1.0)
            pos = positive(np.linalg.norm(e[:, :3], axis=1))
            att = positive(np.linalg.norm(e[:, 3:], axis=1))
            (line,) = top.semilogy(t, pos, **style)
            bottom.semilogy(t, att, **style)
            handles.setdefault(key, line)
            limit = first_limit(r)
            if limit:
                k = min(int(np.searchsorted(t, limit[0])), len(t) - 1)
                for ax, y in ((top, pos), (bottom, att)):
                    (m,) = ax.plot([t[k]], [y[k]], color=colour[key], **wp.LIMIT_MARKER,
                                   label="_limit")
                handles.setdefault("_limit", m)
            if r.status != "ok":
                for ax, y in ((top, pos), (bottom, att)):
                    (m,) = ax.plot([t[-1]], [y[-1]], color=colour[key], **wp.FAILED_MARKER,
                                   label="_failed")
                handles.setdefault("_failed", m)
        top.set_title(f, fontsize="medium")
        top.set_ylabel(wp.axis_label("|position error|", "m"))
        bottom.set_ylabel(wp.axis_label("|attitude error|", "rad"))
        for ax in (top, bottom):
            ax.set_xlabel(wp.axis_label("time", "s"))
            ax.grid(True, which="both", alpha=0.3)
    legend_handles = [handles[k] for k in keys]
    if broke:
        legend_handles.append(_proxy(handles["_limit"]))
    if failed:
        legend_handles.append(_proxy(handles["_failed"]))
    wp.put_legend(legend_ax, legend_handles, labels,
                  title=("run" if per_run else ", ".join(others) or None))
    wp.title(fig, f"{stem}: tracking error norms, one column per controller",
             f"{len(runs)} runs; {len(broke)} broke a limit; {len(failed)} failed")
    return fig


def _proxy(marker_line):
    """A black copy of a marker for the legend (the markers take their run's colour)."""
    from matplotlib.lines import Line2D

    return Line2D([], [], color="black", marker=marker_line.get_marker(),
                  markersize=marker_line.get_markersize(),
                  markerfacecolor=marker_line.get_markerfacecolor(), ls="none")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", help="a wiresim study file (HDF5)")
    parser.add_argument("-o", "--outdir", help="where to write the PNGs (default: beside RESULTS)")
    parser.add_argument("--runs", nargs="+", metavar="ID", help="only these runs (e.g. run-00003)")
    args = parser.parse_args(argv)

    outdir = args.outdir or os.path.dirname(os.path.abspath(args.results))
    stem = os.path.splitext(os.path.basename(args.results))[0]
    written = []
    try:
        with wr.open(args.results) as res:
            ids = res.ids
            if args.runs:
                missing = [r for r in args.runs if r not in ids]
                if missing:
                    sys.exit(f"{args.results}: no run(s) {', '.join(missing)}")
                ids = args.runs
            os.makedirs(outdir, exist_ok=True)
            plotted = []
            for run_id in ids:
                run = res[run_id]
                if errors_of(run) is None:
                    print(f"{run_id}: no series 't' and 'e' (width 6); skipped", file=sys.stderr)
                    continue
                path = os.path.join(outdir, f"{stem}-{run_id}-errors.png")
                wp.save(run_figure(run), path)
                written.append(path)
                plotted.append(run_id)
            if plotted:
                path = os.path.join(outdir, f"{stem}-errors-overlay.png")
                wp.save(overlay_figure(res, plotted, stem), path)
                written.append(path)
    except wr.ResultsError as e:
        sys.exit(f"plot_errors: error: {e}")
    for path in written:
        print(path)
    return 0 if written else 1


if __name__ == "__main__":
    sys.exit(main())
