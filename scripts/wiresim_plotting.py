"""Shared pieces of the plotting scripts (plot_errors.py, plot_summary.py, plot_run.py).

Every figure follows the same rules (docs/results-format.md, "Plotting scripts"): the title is
wrapped to the figure's width with the run id on its first line; legends sit outside the axes;
every axis names its unit; no two curves of one figure share a colour unless they stand for
the same thing (the same swept values in different controller facets); runs that broke a
physical limit carry a marker.
"""

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
from matplotlib import colormaps  # noqa: E402

# Markers for runs that broke a limit and for runs whose status is not ok.
LIMIT_MARKER = dict(marker="v", markersize=8, markerfacecolor="none", markeredgewidth=1.6,
                    ls="none")
FAILED_MARKER = dict(marker="X", markersize=8, ls="none")
LIMIT_LABEL = "broke a limit (wire push or trolley off its travel)"
FAILED_LABEL = "status not ok"
ZERO_TENSION_LABEL = "zero tension"


def distinct_colours(n):
    """n colours, no two alike: tab10 up to 10, tab20 up to 20 (dark hues first), else n
    evenly spaced points of the turbo colour map."""
    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    if n <= 20:  # the ten dark hues first, then their light partners
        order = list(range(0, 20, 2)) + list(range(1, 20, 2))
        return [colormaps["tab20"](i) for i in order[:n]]
    cmap = colormaps["turbo"]
    return [cmap(0.05 + 0.9 * i / (n - 1)) for i in range(n)]


def wrap(text, figure_width_in, fontsize_pt=11.0):
    """Text wrapped to fit a figure `figure_width_in` inches wide (about 0.55 em per
    character), keeping explicit line breaks."""
    chars = max(30, int(figure_width_in * 72.0 / (0.55 * fontsize_pt)))
    lines = []
    for paragraph in text.split("\n"):
        lines.extend(textwrap.wrap(paragraph, chars, break_on_hyphens=False) or [""])
    return "\n".join(lines)


def title(fig, first_line, details=""):
    """A suptitle: `first_line` (the run id or the study) and the wrapped details below it."""
    width = fig.get_size_inches()[0]
    body = first_line if not details else first_line + "\n" + details
    return fig.suptitle(wrap(body, width), fontsize="medium")


def axis_label(name, unit):
    """"name (unit)"; a dimensionless quantity is "(1)"."""
    return f"{name} ({unit or '1'})"


LEGEND_CHAR_IN = 0.075  # width of a character of a "small" (9 pt) legend entry, inches


def legend_width(labels, title=None):
    """Inches a legend of these entries needs: the marker and the longest label."""
    longest = max([len(str(l)) for l in labels] + [len(title or "")] + [8])
    return 0.9 + LEGEND_CHAR_IN * longest


def grid_with_legend(data_width, height, nrows, ncols, labels, legend_title=None,
                     height_ratios=None, sharex=True, sharey=False):
    """A figure of nrows x ncols axes and, to their right, a column holding only the legend
    (so that it never covers data). Returns (fig, axes as a list of rows, legend axes)."""
    labels = [wrap_label(l) for l in labels]
    lw = legend_width([l for label in labels for l in label.split("\n")], legend_title)
    fig = plt.figure(figsize=(data_width + lw, height), layout="constrained")
    gs = fig.add_gridspec(nrows, ncols + 1, width_ratios=[data_width / ncols] * ncols + [lw],
                          height_ratios=height_ratios)
    axes = []
    first = None
    for r in range(nrows):
        row = []
        for c in range(ncols):
            share = {}
            if first is not None and sharex:
                share["sharex"] = first
            if sharey and row:
                share["sharey"] = row[0]
            ax = fig.add_subplot(gs[r, c], **share)
            first = first or ax
            row.append(ax)
        axes.append(row)
    legend_ax = fig.add_subplot(gs[:, ncols])
    legend_ax.axis("off")
    return fig, axes, legend_ax


def wrap_label(label, width=40):
    return "\n".join(textwrap.wrap(str(label), width, break_on_hyphens=False)) or str(label)


def put_legend(legend_ax, handles, labels, title=None):
    """The legend in its own (empty) axes, top left."""
    return legend_ax.legend(handles, [wrap_label(l) for l in labels], loc="upper left",
                            bbox_to_anchor=(0.0, 1.0), borderaxespad=0.0, title=title,
                            fontsize="small", title_fontsize="small", frameon=False,
                            alignment="left")


def new_figure(width, height, **kwargs):
    return plt.figure(figsize=(width, height), layout="constrained", **kwargs)


def save(fig, path, dpi=120):
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
