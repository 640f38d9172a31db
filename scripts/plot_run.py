#!/usr/bin/python3
"""Plot one run's wire tensions and trolley positions against the rail travel.

    /usr/bin/python3 scripts/plot_run.py RESULTS.h5 [--run ID | --where KEY=VALUE ...] [-o OUTDIR]

For the run picked by id or by its swept values (every run when neither is given), writes
STEM-RUN-limits.png: on top the signed tension of wires 1-3 (N) with the zero-tension line and
a triangle wherever a wire started to push (a `wire_push` event); below, one panel per trolley:
its position lambda_i (m) between the ends of its travel [lambda_min, lambda_max] (shaded
outside), with a triangle where it left its travel (`trolley_limit`). Needs the series
`tension` and `trolley` (recorded by default, also in sweeps). Prints the paths written.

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
    if "wires_pulling" in a and not a["wires_pulling"]:
        verdict.append(f"wire {int(a['min_tension_wire']) + 1} pushes {a['min_tension']:.1f} N "
                       f"at t = {a['min_tension_time']:.3g} s")
    if "trolleys_on_rails" in a and not a["trolleys_on_rails"]:
        verdict.append("a trolley left its travel")
    details += ("; " if details else "") + ("limits: " + "; ".join(verdict) if verdict
                                            else "limits: wires pulled, trolleys on their rails")
    return first, details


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


def run_figure(run):
    """The figure of one run's tensions and trolley positions (see __doc__)."""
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
    from matplotlib.lines import Line2D

    def black(h):
        return Line2D([], [], color="black", marker=h.get_marker(), markersize=h.get_markersize(),
                      markerfacecolor="none", markeredgewidth=h.get_markeredgewidth(), ls="none")

    if push_handle is not None:
        handles.append(black(push_handle))
    if leave_handle is not None:
        handles.append(black(leave_handle))
    for row in axes:
        row[0].set_xlabel(wp.axis_label("time", "s"))
        row[0].grid(True, alpha=0.3)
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
    args = parser.parse_args(argv)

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
            for run in runs:
                path = os.path.join(outdir, f"{stem}-{run.id}-limits.png")
                wp.save(run_figure(run), path)
                written.append(path)
    except wr.ResultsError as e:
        sys.exit(f"plot_run: error: {e}")
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
