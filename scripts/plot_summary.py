#!/usr/bin/python3
"""Plot a summary column of a wiresim study against a swept key.

    /usr/bin/python3 scripts/plot_summary.py RESULTS.h5 [-o OUTDIR] [--x KEY] [--y COLUMN]
                                             [--scale auto|linear|log]

Reads the /summary table: x is a numeric swept key (default `loads.body_weight` if it was
swept, else the first numeric swept key), y a numeric summary column (default
`rms_position`, m; a string column such as `status` is refused). One column of axes per
controller (the swept `controller.kind` / `controller.sgn` values), one line per combination of
the other swept keys, in the same colour in every column. A hollow triangle marks a run that
broke a physical limit (a wire would push, a trolley left its travel), a cross a run whose
status is not `ok`; a tension column gets a line at zero tension. If no numeric key was swept
(e.g. only controller.kind), it draws one bar per run instead. The y axis is logarithmic when
the values span more than two decades (--scale auto, the default). Writes one PNG into OUTDIR
(default: the directory of RESULTS.h5) and prints its path.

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


class UsageError(Exception):
    pass


def numeric_columns(table):
    return [n for n in table.dtype.names if table.dtype[n].kind in "fiub"]


def limits_broken(df):
    """Per run: did it break a physical limit (wires pushing, trolleys off their travel)?"""
    broken = np.zeros(len(df), dtype=bool)
    for flag in ("wires_pulling", "trolleys_on_rails"):
        if flag in df.columns:
            broken |= df[flag].to_numpy() == 0
    return broken


def key_label(key):
    unit = wr.unit_of_key(key)
    return f"{key} ({unit})" if unit else f"{key} (unit: see docs/study-format.md)"


def choose_axes(res, table, x, y):
    """(xkey or None, y) after checking them; UsageError says what is wrong."""
    names = table.dtype.names
    numeric = numeric_columns(table)
    if y not in names:
        raise UsageError(f"{res.path}: no summary column '{y}' (numeric columns: "
                         f"{', '.join(numeric)})")
    if y not in numeric:
        raise UsageError(f"{res.path}: --y {y}: '{y}' is a text column, not a number; "
                         f"numeric columns: {', '.join(numeric)}")
    keys = res.swept_keys
    numeric_keys = [k for k in keys if table.dtype[k].kind == "f"]
    if x:
        if x not in numeric_keys:
            raise UsageError(f"{res.path}: '{x}' is not a numeric swept key "
                             f"(numeric swept keys: {', '.join(numeric_keys) or 'none'})")
        return x, y
    if "loads.body_weight" in numeric_keys:
        return "loads.body_weight", y
    return (numeric_keys[0] if numeric_keys else None), y


def summary_figure(res, xkey, ykey, scale="auto", stem=None):
    """The figure of /summary column `ykey` against swept key `xkey` (None: one bar per run)."""
    df = res.summary
    stem = stem or os.path.splitext(os.path.basename(res.path))[0]
    y = df[ykey].to_numpy(dtype=float)
    ok = (df["status"] == "ok").to_numpy()
    broken = limits_broken(df)
    unit = wr.unit_of_column(ykey)
    tension = unit == "N"
    if xkey is None:
        fig = bars_figure(df, res.swept_keys, ykey, y, ok, broken, tension)
        what = f"{ykey} per run"
    else:
        fig = lines_figure(df, res.swept_keys, xkey, ykey, y, ok, broken, tension)
        what = f"{ykey} against {xkey}"
    finite = y[np.isfinite(y)]
    log = scale == "log" or (scale == "auto" and finite.size and finite.min() > 0
                             and finite.max() > 100 * finite.min())
    for ax in fig.axes:
        if ax.axison:
            if log:
                ax.set_yscale("log")
            ax.set_ylabel(wp.axis_label(ykey, unit))
            ax.grid(True, which="both", alpha=0.3)
    wp.title(fig, f"{stem}: {what}",
             f"{len(df)} runs; {int(broken.sum())} broke a limit; {int((~ok).sum())} not ok")
    return fig


def facets_of(df, keys):
    facet_keys = [k for k in CONTROLLER_KEYS if k in keys]
    if not facet_keys:
        return [""] * len(df), [""]
    labels = ["/".join(str(df[k].iloc[i]) for k in facet_keys) for i in range(len(df))]
    return labels, list(dict.fromkeys(labels))


def lines_figure(df, keys, xkey, ykey, y, ok, broken, tension):
    """y against xkey, one column per controller, one line per combination of the rest."""
    x = df[xkey].to_numpy(dtype=float)
    row_facet, facets = facets_of(df, keys)
    others = [k for k in keys if k != xkey and k not in CONTROLLER_KEYS]
    combo = [tuple(str(df[k].iloc[i]) for k in others) for i in range(len(df))]
    combos = list(dict.fromkeys(combo))
    names = [", ".join(c) or "all runs" for c in combos]
    colour = dict(zip(combos, wp.distinct_colours(len(combos))))
    extra = ([wp.ZERO_TENSION_LABEL] if tension else []) + (
        [wp.LIMIT_LABEL] if broken.any() else []) + ([wp.FAILED_LABEL] if (~ok).any() else [])
    legend_title = ", ".join(others) if others else None
    ncols = len(facets)
    fig, axes, legend_ax = wp.grid_with_legend(min(4.5 * ncols, 16.0), 5.0, 1, ncols,
                                               names + extra, legend_title, sharey=True)
    handles = {}
    facet_arr = np.array(row_facet, dtype=object)
    combo_arr = np.empty(len(combo), dtype=object)
    combo_arr[:] = combo
    for c, f in enumerate(facets):
        ax = axes[0][c]
        for cb in combos:
            mask = (facet_arr == f) & np.array([k == cb for k in combo_arr])
            if not mask.any():
                continue
            order = np.argsort(x[mask])
            xs, ys = x[mask][order], y[mask][order]
            oks, brk = ok[mask][order], broken[mask][order]
            (line,) = ax.plot(xs, np.where(oks, ys, np.nan), marker="o", ms=4, lw=1.3,
                              color=colour[cb])
            handles.setdefault(cb, line)
            if brk.any():
                (m,) = ax.plot(xs[brk], ys[brk], color=colour[cb], **wp.LIMIT_MARKER)
                handles.setdefault("_limit", m)
            if not oks.all():
                (m,) = ax.plot(xs[~oks], ys[~oks], color=colour[cb], **wp.FAILED_MARKER)
                handles.setdefault("_failed", m)
        if tension:
            handles["_zero"] = ax.axhline(0.0, color="black", lw=1.0, ls="-", zorder=1)
        if f:
            ax.set_title(f, fontsize="medium")
        ax.set_xlabel(key_label(xkey))
    legend = [handles[cb] for cb in combos]
    if tension:
        legend.append(handles["_zero"])
    if broken.any():
        legend.append(proxy(handles["_limit"]))
    if (~ok).any():
        legend.append(proxy(handles["_failed"]))
    wp.put_legend(legend_ax, legend, names + extra, title=legend_title)
    return fig


def bars_figure(df, keys, ykey, y, ok, broken, tension):
    """One bar per run, coloured by controller; limit breakers hatched, failures crossed."""
    row_facet, facets = facets_of(df, keys)
    colour = dict(zip(facets, wp.distinct_colours(len(facets))))
    labels = []
    for i in range(len(df)):
        values = [str(df[k].iloc[i]) for k in keys]
        labels.append(df["id"].iloc[i] + ("\n" + "\n".join(values) if values else ""))
    names = [f or "all runs" for f in facets]
    extra = ([wp.ZERO_TENSION_LABEL] if tension else []) + (
        [wp.LIMIT_LABEL] if broken.any() else []) + ([wp.FAILED_LABEL] if (~ok).any() else [])
    fig, axes, legend_ax = wp.grid_with_legend(max(4.0, min(1.0 + 0.9 * len(df), 16.0)), 5.5, 1, 1,
                                               names + extra, "controller")
    ax = axes[0][0]
    positions = np.arange(len(df))
    handles = {}
    from matplotlib.patches import Patch

    for i, p in enumerate(positions):
        value = y[i] if np.isfinite(y[i]) else 0.0
        bar = ax.bar([p], [value], color=colour[row_facet[i]],
                     hatch="//" if broken[i] else None, edgecolor="black" if broken[i] else None)
        handles.setdefault(row_facet[i], bar.patches[0])
        if not ok[i]:
            (m,) = ax.plot([p], [value], color="black", **wp.FAILED_MARKER)
            handles.setdefault("_failed", m)
    if tension:
        handles["_zero"] = ax.axhline(0.0, color="black", lw=1.0)
    ax.set_xticks(positions, labels, fontsize="small")
    ax.set_xlabel("run" + (" (below it: " + ", ".join(keys) + ")" if keys else ""))
    legend = [Patch(facecolor=colour[f]) for f in facets]
    if tension:
        legend.append(handles["_zero"])
    if broken.any():
        legend.append(Patch(facecolor="white", edgecolor="black", hatch="//"))
    if (~ok).any():
        legend.append(proxy(handles["_failed"]))
    wp.put_legend(legend_ax, legend, names + extra, title="controller")
    return fig


def proxy(marker_line):
    """A black copy of a marker for the legend (the markers take their line's colour)."""
    from matplotlib.lines import Line2D

    return Line2D([], [], color="black", marker=marker_line.get_marker(),
                  markersize=marker_line.get_markersize(),
                  markerfacecolor=marker_line.get_markerfacecolor(),
                  markeredgewidth=marker_line.get_markeredgewidth(), ls="none")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", help="a wiresim study file (HDF5)")
    parser.add_argument("-o", "--outdir", help="where to write the PNG (default: beside RESULTS)")
    parser.add_argument("--x", help="numeric swept key on the x axis")
    parser.add_argument("--y", default="rms_position",
                        help="numeric summary column (default rms_position)")
    parser.add_argument("--scale", choices=("auto", "linear", "log"), default="auto",
                        help="y axis (auto: log when the values span more than two decades)")
    args = parser.parse_args(argv)

    try:
        with wr.open(args.results) as res:
            table = res.summary_array()
            xkey, ykey = choose_axes(res, table, args.x, args.y)
            stem = os.path.splitext(os.path.basename(args.results))[0]
            fig = summary_figure(res, xkey, ykey, args.scale, stem)
    except UsageError as e:
        parser.error(str(e))  # exit status 2, with the usage line
    except wr.ResultsError as e:
        sys.exit(f"plot_summary: error: {e}")
    name = f"{stem}-{ykey}-per-run.png" if xkey is None else f"{stem}-{ykey}-vs-{xkey}.png"
    outdir = args.outdir or os.path.dirname(os.path.abspath(args.results))
    os.makedirs(outdir, exist_ok=True)
    path = os.path.join(outdir, name)
    wp.save(fig, path)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
