#!/usr/bin/python3
"""Plot one run's wire tensions and trolley positions against the rail travel.

    /usr/bin/python3 scripts/plot_run.py RESULTS.h5 [--run ID | --where KEY=VALUE ...] [-o OUTDIR]

For the run picked by id or by its swept values (every run when neither is given), writes
STEM-RUN-limits.png: on top the signed tension of wires 1-3 (N) with the zero-tension line and
a triangle wherever a wire started to push (a `wire_push` event); below, one panel per trolley:
its position lambda_i (m) between the ends of its travel [lambda_min, lambda_max] (shaded
outside), with a triangle where it left its travel (`trolley_limit`). Needs the series
`tension` and `trolley` (recorded by default, also in sweeps). Prints the paths written.

A run on the elastic plant (MODEL.md §10; it records `tension_cmd`) shows instead the actual rope
tensions t_i >= 0 (solid) with the commanded t_i* (dashed, its own colour; drawn as steps for a
sampled controller, which holds them from each sample), a triangle where each wire first
went slack (its first `slack` event), and the trolley commands λ_i* (dashed) with a triangle
where each trolley first reached a rail end (`stop_arrive`). `--time T0 T1` shows only that
window (e.g. a few samples of a sampled controller's held commands).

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

CONTROLLER_KEYS = ("controller.kind", "controller.sgn")


def run_title(run):
    first = f"{run.id}: {run.controller}"
    if run.status != "ok":
        first += f" [{run.status}]"
    details = ", ".join(f"{k}={v}" for k, v in run.swept.items() if k not in CONTROLLER_KEYS)
    a = run.attrs
    verdict = []
    if "rig_min_tension" in a:  # the elastic plant: a rope never pushes; slack and stops count
        slack = np.asarray(a["rig_slack_events"], dtype=float)
        slack_time = np.asarray(a["rig_slack_time"], dtype=float)
        stops = np.asarray(a["rig_stop_arrivals"], dtype=float)
        lo = np.asarray(a["rig_min_tension"], dtype=float)
        hi = np.asarray(a["rig_max_tension"], dtype=float)
        rig = [f"actual tension {lo.min():.1f}..{hi.max():.1f} N"]
        rig.append(f"{int(slack.sum())} slack events ({slack_time.sum():.3g} s slack)"
                   if slack.sum() else "every wire taut")
        rig.append(f"{int(stops.sum())} stop arrivals" if stops.sum() else "no trolley at a stop")
        details += ("; " if details else "") + "rig: " + ", ".join(rig)
        return first, details
    if "wires_pulling" in a and not a["wires_pulling"]:
        verdict.append(f"wire {int(a['min_tension_wire']) + 1} pushes {a['min_tension']:.1f} N "
                       f"at t = {a['min_tension_time']:.3g} s")
    if "trolleys_on_rails" in a and not a["trolleys_on_rails"]:
        verdict.append("a trolley left its travel")
    details += ("; " if details else "") + ("limits: " + "; ".join(verdict) if verdict
                                            else "limits: wires pulled, trolleys on their rails")
    return first, details


def black(handle):
    """A legend entry for a limit marker: the marker's shape, in black (it marks every wire)."""
    from matplotlib.lines import Line2D
    return Line2D([], [], color="black", marker=handle.get_marker(),
                  markersize=handle.get_markersize(), markerfacecolor="none",
                  markeredgewidth=handle.get_markeredgewidth(), ls="none")


def first_time(t, y, outside, events, j):
    """(t, y) where limit j was first broken: its first event (exact, root-located; y = the
    event's value) or, if earlier or without events, the first output sample beyond the limit;
    None if never."""
    found = []
    mine = events[events["index"] == j]
    if len(mine):
        found.append((float(mine["t"].iloc[0]), float(mine["value"].iloc[0])))
    if outside.any():
        k = int(np.argmax(outside))
        found.append((float(t[k]), float(y[k])))
    return min(found) if found else None


def run_figure(run, window=None):
    """The figure of one run's tensions and trolley positions (see __doc__); `window`: (t0, t1)
    to show only that time span."""
    if "tension_cmd" in run.channels:
        return elastic_run_figure(run, window)
    for name in ("tension", "trolley"):
        if name not in run.channels:
            raise wr.ResultsError(f"{run.id}: no series '{name}' (series: "
                                  f"{', '.join(run.channels) or 'none'}); add it to "
                                  "output.channels")
    tension = run.series("tension")
    trolley = run.series("trolley")
    travel = np.asarray(run.parameter("geometry/rail_travel"), dtype=float).reshape(3, 2)
    ev = run.events()
    pushes = ev[ev["kind"] == "wire_push"]
    leaves = ev[ev["kind"] == "trolley_limit"]

    colours = wp.distinct_colours(3)
    labels = list(tension.labels) + [wp.ZERO_TENSION_LABEL, "travel [λmin, λmax]",
                                     "outside the travel"]
    first_push = [first_time(tension.t, tension.column(j), tension.column(j) < 0, pushes, j)
                  for j in range(3)]
    first_exit = [first_time(trolley.t, trolley.column(j), (trolley.column(j) < travel[j, 0])
                             | (trolley.column(j) > travel[j, 1]), leaves, j) for j in range(3)]
    if any(t is not None for t in first_push):
        labels.append("a wire first pushes")
    if any(t is not None for t in first_exit):
        labels.append("a trolley first leaves its travel")
    fig, axes, legend_ax = wp.grid_with_legend(7.5, 9.0, 4, 1, labels, "wire / trolley",
                                               height_ratios=[2.2, 1, 1, 1])
    top = axes[0][0]
    handles = []
    for j in range(3):
        handles += top.plot(tension.t, tension.column(j), color=colours[j], lw=1.2)
    zero = top.axhline(0.0, color="black", lw=1.0, zorder=1)
    handles.append(zero)
    lo, hi = top.get_ylim()
    if lo < 0:
        top.axhspan(lo, 0.0, color="tab:red", alpha=0.08, lw=0)
        top.set_ylim(lo, hi)
    top.set_ylabel(wp.axis_label("signed tension", tension.units[0]))
    top.set_title("wire tensions (negative: the wire would have to push)", fontsize="medium")
    push_handle = None
    for j, first in enumerate(first_push):
        if first is not None:  # at zero tension, where the wire starts to push
            (push_handle,) = top.plot([first[0]], [0.0], color=colours[j], **wp.LIMIT_MARKER)

    band_handle = outside_handle = leave_handle = None
    for j in range(3):
        ax = axes[j + 1][0]
        lam = trolley.column(j)
        lmin, lmax = travel[j]
        ax.plot(trolley.t, lam, color=colours[j], lw=1.2)
        band_handle = ax.axhline(lmin, color="0.35", ls="--", lw=1.0)
        ax.axhline(lmax, color="0.35", ls="--", lw=1.0)
        span = max(lmax - lmin, 1e-9)
        lo = min(lmin - 0.08 * span, np.nanmin(lam) - 0.03 * span)
        hi = max(lmax + 0.08 * span, np.nanmax(lam) + 0.03 * span)
        outside_handle = ax.axhspan(lo, lmin, color="tab:red", alpha=0.08, lw=0)
        ax.axhspan(lmax, hi, color="tab:red", alpha=0.08, lw=0)
        ax.set_ylim(lo, hi)
        ax.set_ylabel(wp.axis_label(f"{trolley.labels[j]}: λ{j + 1}", trolley.units[j]))
        if first_exit[j] is not None:
            (leave_handle,) = ax.plot([first_exit[j][0]], [first_exit[j][1]], color=colours[j],
                                      **wp.LIMIT_MARKER)
    handles += [band_handle, outside_handle]
    if push_handle is not None:
        handles.append(black(push_handle))
    if leave_handle is not None:
        handles.append(black(leave_handle))
    for row in axes:
        row[0].set_xlabel(wp.axis_label("time", "s"))
        row[0].grid(True, alpha=0.3)
    wp.put_legend(legend_ax, handles, labels, title="wire / trolley")
    wp.title(fig, *run_title(run))
    if window is not None:
        for row in axes:
            row[0].set_xlim(*window)
    return fig


def _windowed(series, window):
    """The rows of a series inside the window (all of them without one)."""
    if window is None:
        return series.t, series.values
    keep = (series.t >= window[0]) & (series.t <= window[1])
    return series.t[keep], series.values[keep]


def elastic_run_figure(run, window=None):
    """A run on the elastic plant: actual and commanded tensions, trolleys and their commands
    against the travel, first slack and first stop arrival per wire / trolley."""
    for name in ("tension", "tension_cmd", "trolley", "trolley_cmd"):
        if name not in run.channels:
            raise wr.ResultsError(f"{run.id}: no series '{name}' (series: "
                                  f"{', '.join(run.channels) or 'none'})")
    tension, command = run.series("tension"), run.series("tension_cmd")
    trolley, trolley_cmd = run.series("trolley"), run.series("trolley_cmd")
    travel = np.asarray(run.parameter("geometry/rail_travel"), dtype=float).reshape(3, 2)
    ev = run.events()
    if window is not None:
        ev = ev[(ev["t"] >= window[0]) & (ev["t"] <= window[1])]
    slack = ev[ev["kind"] == "slack"]
    arrive = ev[ev["kind"] == "stop_arrive"]
    first_slack = [float(slack[slack["index"] == j]["t"].iloc[0])
                   if (slack["index"] == j).any() else None for j in range(3)]
    first_stop = [(float(arrive[arrive["index"] == j]["t"].iloc[0]),
                   float(arrive[arrive["index"] == j]["value"].iloc[0]))
                  if (arrive["index"] == j).any() else None for j in range(3)]

    # A sampled controller's commands are held from each sample: drawn as steps.
    try:
        sampled = wr.text(run.parameter("controller/realisation")) == "sampled"
    except (KeyError, wr.ResultsError):
        sampled = False
    held = dict(drawstyle="steps-post") if sampled else {}
    # the actual values in colours 0-2, the commands (dashed) in colours 3-5: no colour twice;
    # in a window the axes show the data's own range: no zero line or travel ends to name
    colours = wp.distinct_colours(6)
    labels = list(tension.labels) + [f"{w}: commanded t{j + 1}*, λ{j + 1}*"
                                     for j, w in enumerate(tension.labels)] + (
        [] if window is not None else [wp.ZERO_TENSION_LABEL, "travel [λmin, λmax]"])
    if any(t is not None for t in first_slack):
        labels.append("a wire first goes slack")
    if any(t is not None for t in first_stop):
        labels.append("a trolley first reaches a rail end")
    fig, axes, legend_ax = wp.grid_with_legend(7.5, 9.0, 4, 1, labels, "wire / trolley",
                                               height_ratios=[2.2, 1, 1, 1])
    top = axes[0][0]
    handles = []
    t_act, v_act = _windowed(tension, window)
    t_cmd, v_cmd = _windowed(command, window)
    for j in range(3):
        handles += top.plot(t_act, v_act[:, j], color=colours[j], lw=1.2)
    for j in range(3):
        handles += top.plot(t_cmd, v_cmd[:, j], color=colours[3 + j], lw=0.9, ls="--", **held)
    zero = top.axhline(0.0, color="black", lw=1.0, zorder=1)
    if window is None:
        handles.append(zero)
    if window is not None and len(t_act):  # the window's own range (0 need not be in it)
        both = np.concatenate([v_act.ravel(), v_cmd.ravel()])
        lo, hi = float(np.nanmin(both)), float(np.nanmax(both))
        pad = 0.05 * max(hi - lo, 1e-6)
        top.set_ylim(lo - pad, hi + pad)
    elif len(t_act):
        # A lost body commands (and stretches) far beyond the rig's working range: a symmetric
        # log axis, linear up to the 90th percentile of the actual tensions, keeps both visible.
        typical = float(np.nanpercentile(v_act, 90))
        peak = float(np.nanmax(np.concatenate([v_act.ravel(), v_cmd.ravel()])))
        if typical > 0 and peak > 50.0 * typical:
            top.set_yscale("symlog", linthresh=typical)
    top.set_ylabel(wp.axis_label("actual tension t_i", tension.units[0]))
    top.set_title("actual rope tensions (solid; a rope never pushes, 0 = slack) and the "
                  "commanded t_i* (dashed)", fontsize="medium")
    slack_handle = None
    for j, t0 in enumerate(first_slack):
        if t0 is not None:
            (slack_handle,) = top.plot([t0], [0.0], color=colours[j], **wp.LIMIT_MARKER)

    band_handle = stop_handle = None
    t_lam, v_lam = _windowed(trolley, window)
    t_lcmd, v_lcmd = _windowed(trolley_cmd, window)
    for j in range(3):
        ax = axes[j + 1][0]
        lmin, lmax = travel[j]
        ax.plot(t_lam, v_lam[:, j], color=colours[j], lw=1.2)
        ax.plot(t_lcmd, v_lcmd[:, j], color=colours[3 + j], lw=0.9, ls="--", **held)
        band_handle = ax.axhline(lmin, color="0.35", ls=":", lw=1.0)
        ax.axhline(lmax, color="0.35", ls=":", lw=1.0)
        span = max(lmax - lmin, 1e-9)
        ax.set_ylim(lmin - 0.05 * span, lmax + 0.05 * span)
        if window is not None and len(t_lam):  # the window's own range
            both = np.concatenate([v_lam[:, j], v_lcmd[:, j]])
            lo, hi = float(np.nanmin(both)), float(np.nanmax(both))
            pad = 0.1 * max(hi - lo, 1e-6)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(wp.axis_label(f"{trolley.labels[j]}: λ{j + 1}", trolley.units[j]))
        if first_stop[j] is not None:
            (stop_handle,) = ax.plot([first_stop[j][0]], [first_stop[j][1]], color=colours[j],
                                     **wp.LIMIT_MARKER)
    if window is None:
        handles.append(band_handle)

    if slack_handle is not None:
        handles.append(black(slack_handle))
    if stop_handle is not None:
        handles.append(black(stop_handle))
    for row in axes:
        row[0].set_xlabel(wp.axis_label("time", "s"))
        row[0].grid(True, alpha=0.3)
        if window is not None:
            row[0].set_xlim(*window)
    wp.put_legend(legend_ax, handles, labels, title="wire / trolley")
    wp.title(fig, *run_title(run))
    return fig


def _condition(text):
    key, eq, value = text.partition("=")
    if not eq or not key:
        raise argparse.ArgumentTypeError(f"'{text}' is not KEY=VALUE")
    return key, value


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", help="a wiresim study file (HDF5)")
    parser.add_argument("-o", "--outdir", help="where to write the PNGs (default: beside RESULTS)")
    parser.add_argument("--run", nargs="+", metavar="ID", help="these runs (e.g. run-00003)")
    parser.add_argument("--where", type=_condition, action="append", default=[],
                        metavar="KEY=VALUE", help="the runs with these swept values (repeatable)")
    parser.add_argument("--time", nargs=2, type=float, metavar=("T0", "T1"),
                        help="show only this time window (s); the file name gets -T0-T1")
    parser.add_argument("--suffix", default="limits",
                        help="file name ending, STEM-RUN-SUFFIX.png (default: limits)")
    args = parser.parse_args(argv)
    if args.time is not None and not args.time[0] < args.time[1]:
        parser.error("--time needs T0 < T1")

    outdir = args.outdir or os.path.dirname(os.path.abspath(args.results))
    stem = os.path.splitext(os.path.basename(args.results))[0]
    written = []
    try:
        with wr.open(args.results) as res:
            if args.run:
                runs = [res[i] for i in args.run]
            elif args.where:
                runs = res.runs(dict(args.where))
                if not runs:
                    raise wr.ResultsError(f"{args.results}: no run has "
                                          + ", ".join(f"{k}={v}" for k, v in args.where))
            else:
                runs = list(res)
            os.makedirs(outdir, exist_ok=True)
            window = tuple(args.time) if args.time else None
            tail = f"-{args.time[0]:g}-{args.time[1]:g}" if args.time else ""
            for run in runs:
                path = os.path.join(outdir, f"{stem}-{run.id}-{args.suffix}{tail}.png")
                wp.save(run_figure(run, window), path)
                written.append(path)
    except wr.ResultsError as e:
        sys.exit(f"plot_run: error: {e}")
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
