#!/usr/bin/python3
"""Plot a tracking-error metric of a wiresim study against a swept key.

    /usr/bin/python3 scripts/plot_summary.py RESULTS.h5 [-o OUTDIR] [--x KEY] [--y COLUMN]
                                             [--scale auto|linear|log]

Reads the /summary table: x is a numeric swept key (default `loads.body_weight` if it was
swept, else the first numeric swept key), y a metric column (default `rms_position`, m). One
line per combination of the other swept keys (e.g. controller kind and gait level); runs whose
status is not `ok` are drawn as crosses. If no numeric key was swept (e.g. only
controller.kind), it draws one bar per run instead. The y axis is logarithmic when the values
span more than two decades (--scale auto, the default). Writes one PNG into OUTDIR (default:
the directory of RESULTS.h5) and prints its path.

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

UNITS = {"position": "m", "attitude": "rad", "tension": "N", "time": "s"}


def text(value):
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode("utf-8", "replace")
    return str(value)


def column(table, name):
    """A column as a numpy array; string columns decoded to str."""
    values = table[name]
    if values.dtype.kind == "S":
        return np.array([text(v) for v in values], dtype=object)
    return values


def swept_keys(dataset):
    keys = dataset.attrs.get("swept_keys")
    if keys is not None:
        return [text(k) for k in np.atleast_1d(keys)]
    return [n for n in dataset.dtype.names if "." in n]  # dotted study keys


def unit_of(name):
    for word, unit in UNITS.items():
        if word in name:
            return unit
    return ""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", help="a wiresim study file (HDF5)")
    parser.add_argument("-o", "--outdir", help="where to write the PNG (default: beside RESULTS)")
    parser.add_argument("--x", help="numeric swept key on the x axis")
    parser.add_argument("--y", default="rms_position", help="summary column (default rms_position)")
    parser.add_argument("--scale", choices=("auto", "linear", "log"), default="auto",
                        help="y axis (auto: log when the values span more than two decades)")
    args = parser.parse_args(argv)

    with h5py.File(args.results, "r") as f:
        if "summary" not in f:
            sys.exit(f"{args.results}: no /summary table: not an assembled wiresim study file")
        dataset = f["summary"]
        table = dataset[()]
        keys = swept_keys(dataset)
    names = table.dtype.names
    numeric = [k for k in keys if table.dtype[k].kind == "f"]
    if args.y not in names:
        sys.exit(f"{args.results}: no summary column '{args.y}'")
    if args.x:
        if args.x not in numeric:
            sys.exit(f"{args.results}: '{args.x}' is not a numeric swept key "
                     f"(numeric swept keys: {', '.join(numeric) or 'none'})")
        xkey = args.x
    elif "loads.body_weight" in numeric:
        xkey = "loads.body_weight"
    elif numeric:
        xkey = numeric[0]
    else:
        xkey = None  # nothing numeric was swept: one bar per run

    y = column(table, args.y).astype(float)
    ok = column(table, "status") == "ok"
    stem = os.path.splitext(os.path.basename(args.results))[0]
    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    if xkey is None:
        plot_bars(ax, table, keys, y, ok)
        ax.set_title(f"{stem}: {args.y} per run", fontsize="medium")
        name = f"{stem}-{args.y}-per-run.png"
    else:
        plot_lines(ax, table, keys, xkey, y, ok)
        ax.set_xlabel(xkey)
        ax.set_title(f"{stem}: {args.y} against {xkey}", fontsize="medium")
        name = f"{stem}-{args.y}-vs-{xkey}.png"
    finite = y[np.isfinite(y)]
    if args.scale == "log" or (args.scale == "auto" and finite.size and finite.min() > 0
                               and finite.max() > 100 * finite.min()):
        ax.set_yscale("log")
    unit = unit_of(args.y)
    ax.set_ylabel(f"{args.y} ({unit})" if unit else args.y)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")

    outdir = args.outdir or os.path.dirname(os.path.abspath(args.results))
    os.makedirs(outdir, exist_ok=True)
    path = os.path.join(outdir, name)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(path)
    return 0


def plot_lines(ax, table, keys, xkey, y, ok):
    """y against xkey, one line per combination of the other swept keys."""
    x = column(table, xkey).astype(float)
    others = [k for k in keys if k != xkey]
    other_values = [column(table, k) for k in others]
    combos = sorted(set(zip(*other_values))) if others else [()]
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = ("-", "--", ":", "-.")
    for n, combo in enumerate(combos):
        mask = np.ones(len(table), dtype=bool)
        for values, v in zip(other_values, combo):
            mask &= values == v
        order = np.argsort(x[mask])
        xs, ys, oks = x[mask][order], y[mask][order], ok[mask][order]
        label = ", ".join(f"{k}={v}" for k, v in zip(others, combo)) or "all runs"
        # Past the palette's length, lines differ by style too (no two look alike).
        colour = palette[n % len(palette)]
        style = styles[(n // len(palette)) % len(styles)]
        ax.plot(xs, np.where(oks, ys, np.nan), marker="o", ls=style, color=colour, label=label)
        if not oks.all():
            ax.plot(xs[~oks], ys[~oks], "x", color=colour, markersize=9)
    if not ok.all():
        ax.plot([], [], "kx", label="status not ok")


def plot_bars(ax, table, keys, y, ok):
    """One bar per run, labelled with its swept values; failed runs hatched."""
    ids = column(table, "id")
    labels = []
    for i in range(len(table)):
        values = [text(column(table, k)[i]) for k in keys]
        labels.append(ids[i] + ("\n" + ", ".join(values) if values else ""))
    positions = np.arange(len(table))
    bars = ax.bar(positions, np.where(np.isfinite(y), y, 0.0), color="C0", label="status ok")
    for bar, good in zip(bars, ok):
        if not good:
            bar.set_color("C3")
            bar.set_hatch("//")
    if not ok.all():
        ax.bar([], [], color="C3", hatch="//", label="status not ok")
    ax.set_xticks(positions, labels, fontsize="small")


if __name__ == "__main__":
    sys.exit(main())
