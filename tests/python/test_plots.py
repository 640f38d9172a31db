#!/usr/bin/python3
"""The plotting scripts, through the matplotlib Figures they build (Agg backend), on a study
written by the freshly built wiresim: a unit on every axis, legends outside every axes and
inside the figure, no two curves of an axes in one colour, wrapped titles that start with the
run id, the zero-tension line, markers on the runs that broke a limit, and a text --y refused.

    /usr/bin/python3 tests/python/test_plots.py [PlotErrors|PlotSummary|PlotRun]
"""

import os
import re
import subprocess
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fixture  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

import plot_errors  # noqa: E402
import plot_run  # noqa: E402
import plot_summary  # noqa: E402
import wiresim_plotting as wp  # noqa: E402
import wiresim_results as wr  # noqa: E402

STUDY = None
UNIT = re.compile(r"\(([^()]+)\)$")


def setUpModule():
    global STUDY
    STUDY = fixture.SmallStudy()


def tearDownModule():
    STUDY.cleanup()


def data_axes(fig):
    return [ax for ax in fig.axes if ax.axison]


def data_lines(ax):
    """Curves drawn in data coordinates with more than one point (not axhline/axvline, not
    marker-only lines)."""
    return [l for l in ax.get_lines() if l.get_transform() == ax.transData
            and len(l.get_xdata()) > 1 and l.get_linestyle() != "None"]


def markers(ax, marker):
    return [l for l in ax.get_lines() if l.get_marker() == marker and l.get_linestyle() == "None"]


def hlines_at(ax, y):
    return [l for l in ax.get_lines() if l.get_transform() != ax.transData
            and np.allclose(np.asarray(l.get_ydata(), dtype=float), y)
            and list(l.get_xdata()) == [0, 1]]


class FigureChecks(unittest.TestCase):
    """The rules every figure follows (docs/results-format.md, Plotting scripts)."""

    def check_figure(self, fig, first_line):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        figure_box = fig.bbox
        axes = data_axes(fig)
        self.assertGreater(len(axes), 0)
        # A unit on every axis that shows numbers; a categorical x axis shows run ids.
        for ax in axes:
            self.assertRegex(ax.get_ylabel(), UNIT, "y axis without a unit")
            ticks = [t.get_text() for t in ax.get_xticklabels()]
            if any(t.startswith("run-") for t in ticks):
                continue
            self.assertRegex(ax.get_xlabel(), UNIT, "x axis without a unit")
        # Legends: outside every data axes, inside the figure.
        legends = [l for l in fig.legends] + [ax.get_legend() for ax in fig.axes
                                              if ax.get_legend() is not None]
        self.assertGreater(len(legends), 0)
        for legend in legends:
            box = legend.get_window_extent(renderer)
            for ax in axes:
                a = ax.get_window_extent(renderer)
                overlap_w = min(box.x1, a.x1) - max(box.x0, a.x0)
                overlap_h = min(box.y1, a.y1) - max(box.y0, a.y0)
                self.assertFalse(overlap_w > 0 and overlap_h > 0,
                                 f"legend {box} covers axes {a}")
            self.assertGreaterEqual(box.x0, figure_box.x0 - 1)
            self.assertLessEqual(box.x1, figure_box.x1 + 1, "legend cut off at the right")
        # No two curves of one axes share a colour.
        for ax in axes:
            colours = [to_rgba(l.get_color()) for l in data_lines(ax)]
            self.assertEqual(len(colours), len(set(colours)), f"repeated colour in {ax}")
        # The title: the run id (or study) first, wrapped to fit the figure.
        title = fig._suptitle
        self.assertIsNotNone(title)
        self.assertEqual(title.get_text().split("\n")[0], first_line)
        box = title.get_window_extent(renderer)
        self.assertGreaterEqual(box.x0, figure_box.x0 - 1)
        self.assertLessEqual(box.x1, figure_box.x1 + 1, "title wider than the figure")
        return axes

    def legend_texts(self, fig):
        legends = [l for l in fig.legends] + [ax.get_legend() for ax in fig.axes
                                              if ax.get_legend() is not None]
        return [t.get_text().replace("\n", " ") for legend in legends for t in legend.get_texts()]


class PlotErrors(FigureChecks):
    def test_one_run_figure(self):
        with wr.open(STUDY.path) as res:
            run = res["run-00006"]  # the lifting table: wires push, trolleys leave
            fig = plot_errors.run_figure(run)
            e = run.series("e")
        axes = self.check_figure(fig, "run-00006: adaptive")
        self.assertEqual(axes[0].get_ylabel(), "position error (m)")
        self.assertEqual(axes[1].get_ylabel(), "attitude error (rad)")
        np.testing.assert_array_equal(data_lines(axes[0])[2].get_ydata(), e.values[:, 2])
        self.assertIn("limits broken: wires, trolleys", fig._suptitle.get_text())
        self.assertTrue(any(t.startswith("first limit broken") for t in self.legend_texts(fig)))

    def test_overlay_facets_by_controller_with_one_colour_per_combination(self):
        with wr.open(STUDY.path) as res:
            fig = plot_errors.overlay_figure(res, res.ids, "small")
            df = res.summary
        axes = self.check_figure(fig, "small: tracking error norms, one column per controller")
        self.assertEqual([ax.get_title() for ax in axes[:3]],
                         ["adaptive/filippov", "robust/filippov", "robust/boundary_layer"])
        self.assertEqual(len(axes), 6)  # 2 rows x 3 controllers
        broken = (df["wires_pulling"] == 0) | (df["trolleys_on_rails"] == 0)
        facet = df["controller.kind"] + "/" + df["controller.sgn"]
        for ax in axes:
            runs_here = df[facet == ax.get_title()] if ax.get_title() else None
            if runs_here is not None:
                self.assertEqual(len(data_lines(ax)), 4)  # 2 models x 2 weights
                self.assertEqual(len(markers(ax, "v")), int(broken[facet == ax.get_title()].sum()))
        # The same combination has the same colour in every column, and four distinct ones.
        colour_sets = [[to_rgba(l.get_color()) for l in data_lines(ax)] for ax in axes[:3]]
        self.assertEqual(colour_sets[0], colour_sets[1])
        self.assertEqual(colour_sets[0], colour_sets[2])
        self.assertEqual(len(set(colour_sets[0])), 4)
        self.assertIn(wp.LIMIT_LABEL, self.legend_texts(fig))

    def test_script_writes_every_run_and_the_overlay(self):
        out = STUDY.file("errors")
        r = subprocess.run([sys.executable, os.path.join(fixture.SCRIPTS, "plot_errors.py"),
                            STUDY.path, "-o", out], capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        printed = r.stdout.split()
        self.assertEqual(len(printed), 13)
        for path in printed:
            self.assertGreater(os.path.getsize(path), 10000)


class PlotSummary(FigureChecks):
    def test_min_tension_against_weight_has_the_zero_line_and_limit_markers(self):
        with wr.open(STUDY.path) as res:
            fig = plot_summary.summary_figure(res, "loads.body_weight", "min_tension")
            df = res.summary
        axes = self.check_figure(fig, "small: min_tension against loads.body_weight")
        self.assertEqual(len(axes), 3)
        for ax in axes:
            self.assertEqual(ax.get_xlabel(), "loads.body_weight (N)")
            self.assertEqual(ax.get_ylabel(), "min_tension (N)")
            self.assertEqual(len(hlines_at(ax, 0.0)), 1, "no zero-tension line")
            self.assertEqual(len(data_lines(ax)), 2)  # gait and table
        broken = int(((df["wires_pulling"] == 0) | (df["trolleys_on_rails"] == 0)).sum())
        marked = sum(len(l.get_xdata()) for ax in axes for l in markers(ax, "v"))
        self.assertEqual(marked, broken)
        # The points are the table's: the table runs' line is the minimum tension of its runs.
        robust = axes[1]
        ys = sorted(float(v) for l in data_lines(robust) for v in l.get_ydata())
        expected = df[(df["controller.kind"] == "robust") & (df["controller.sgn"] == "filippov")]
        self.assertEqual(ys, sorted(expected["min_tension"]))
        texts = self.legend_texts(fig)
        self.assertIn(wp.ZERO_TENSION_LABEL, texts)
        self.assertIn(wp.LIMIT_LABEL, texts)

    def test_rms_attitude_spanning_decades_is_on_a_log_axis_without_a_zero_line(self):
        with wr.open(STUDY.path) as res:
            fig = plot_summary.summary_figure(res, "loads.body_weight", "rms_attitude")
        axes = self.check_figure(fig, "small: rms_attitude against loads.body_weight")
        self.assertEqual(axes[0].get_yscale(), "log")
        self.assertEqual(axes[0].get_ylabel(), "rms_attitude (rad)")
        self.assertEqual(hlines_at(axes[0], 0.0), [])

    def test_bars_when_no_number_was_swept(self):
        with wr.open(STUDY.path) as res:
            fig = plot_summary.summary_figure(res, None, "max_attitude")
        self.check_figure(fig, "small: max_attitude per run")

    def test_a_text_column_is_refused_with_a_message(self):
        r = subprocess.run([sys.executable, os.path.join(fixture.SCRIPTS, "plot_summary.py"),
                            STUDY.path, "--y", "status", "-o", STUDY.file("s")],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 2)
        self.assertIn("'status' is a text column, not a number", r.stderr)
        self.assertIn("numeric columns: index", r.stderr)
        self.assertNotIn("Traceback", r.stderr)
        self.assertFalse(os.path.exists(STUDY.file("s")))

    def test_script_writes_the_png(self):
        r = subprocess.run([sys.executable, os.path.join(fixture.SCRIPTS, "plot_summary.py"),
                            STUDY.path, "--y", "min_tension", "-o", STUDY.file("s2")],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout.strip(),
                         STUDY.file("s2/small-min_tension-vs-loads.body_weight.png"))


class PlotRun(FigureChecks):
    def test_tensions_and_trolleys_against_the_travel(self):
        with wr.open(STUDY.path) as res:
            run = res["run-00006"]
            fig = plot_run.run_figure(run)
            tension = run.series("tension")
            trolley = run.series("trolley")
            travel = run.parameter("geometry/rail_travel")
            pushes = run.events()
            pushes = pushes[pushes["kind"] == "wire_push"]
        axes = self.check_figure(fig, "run-00006: adaptive")
        self.assertEqual(len(axes), 4)
        top = axes[0]
        self.assertEqual(top.get_ylabel(), "signed tension (N)")
        self.assertEqual(len(hlines_at(top, 0.0)), 1, "no zero-tension line")
        for j in range(3):
            np.testing.assert_array_equal(data_lines(top)[j].get_ydata(), tension.values[:, j])
        # A marker at zero tension where each wire first pushes, at its first wire_push event.
        marks = markers(top, "v")
        self.assertEqual(len(marks), 3)
        for j, m in enumerate(marks):
            first = pushes[pushes["index"] == j]["t"].iloc[0]
            self.assertAlmostEqual(float(m.get_xdata()[0]), min(
                first, tension.t[np.argmax(tension.values[:, j] < 0)]))
            self.assertEqual(float(m.get_ydata()[0]), 0.0)
        for j, ax in enumerate(axes[1:]):
            self.assertEqual(ax.get_ylabel(), f"trolley {j + 1}: λ{j + 1} (m)")
            np.testing.assert_array_equal(data_lines(ax)[0].get_ydata(), trolley.values[:, j])
            self.assertEqual(len(hlines_at(ax, travel[j, 0])), 1, "no line at λmin")
            self.assertEqual(len(hlines_at(ax, travel[j, 1])), 1, "no line at λmax")
            lo, hi = ax.get_ylim()
            self.assertLess(lo, travel[j, 0])
            self.assertGreater(hi, travel[j, 1])
        self.assertIn("limits: wire 3 pushes", fig._suptitle.get_text())

    def test_a_run_within_its_limits_has_no_markers(self):
        with wr.open(STUDY.path) as res:
            run = res["run-00001"]
            self.assertEqual(run.limits_broken, [])
            fig = plot_run.run_figure(run)
        axes = self.check_figure(fig, "run-00001: robust/filippov")
        self.assertEqual(sum(len(markers(ax, "v")) for ax in axes), 0)
        self.assertIn("wires pulled, trolleys on their rails", fig._suptitle.get_text())

    def test_script_picks_a_run_by_its_swept_values(self):
        r = subprocess.run([sys.executable, os.path.join(fixture.SCRIPTS, "plot_run.py"),
                            STUDY.path, "--where", "model=table", "--where", "body_weight=400",
                            "--where", "kind=adaptive", "-o", STUDY.file("r")],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout.split(), [STUDY.file("r/small-run-00006-limits.png")])


ELASTIC = None  # the elastic study below, written once by the first test that needs it

ELASTIC_STUDY = """\
[study]
name = "rigsmall"
[geometry]
file = "{rails}"
[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]
goal = [5.0, 6.0, 1.0, 0.1, 0.3, 0.7]
duration = 8.0
[loads]
model = "harmonic"
force_mean = [33.45, 37.16, 450.0]
force_amplitude = [0.0, 0.0, 150.0]
torque_mean = [5.0, 5.0, 0.0]
torque_amplitude = [0.0, 0.0, 0.0]
frequency = 3.141592653589793
[plant]
kind = "elastic"
[controller]
sgn = "sampled"
lambda = 5.0
kd = {{ position = 300.0, attitude = 8.0 }}
[controller.adaptation_rate]
mass = 10.0
force = 1e3
torque = 20.0
inertia = 0.1
[controller.initial_estimate]
force = [33.45, 37.16, 450.0]
torque = [5.0, 5.0, 0.0]
[controller.robust_bounds]
nominal = {{ mass = 8.0, force = [33.45, 37.16, 450.0], torque = [5.0, 5.0, 0.0] }}
bound = {{ mass = 3.0, force = [50.0, 50.0, 200.0], torque = [10.0, 10.0, 10.0] }}
[solver]
horizon = 8.0
[output]
interval = 0.001
[[sweep]]
key = "controller.kind"
values = ["adaptive", "robust"]
"""


def elastic_study():
    """Two sampled runs on the §11 rig (elastic plant): the adaptive law, taut for 8 s, and the
    robust law, whose wires go slack within 0.05 s and which loses the body at 0.38 s
    (status plant_limit: wiresim exits 3, a run failed; docs/verdict.md)."""
    global ELASTIC
    if ELASTIC is None:
        path = os.path.join(STUDY.dir, "rigsmall.h5")
        study = os.path.join(STUDY.dir, "rigsmall.toml")
        with open(study, "w") as f:
            f.write(ELASTIC_STUDY.format(rails=os.path.join(fixture.SOURCE, "data",
                                                            "rig_rails.toml")))
        r = fixture.wiresim("run", study, "-o", path, "-q", "-j", "1")
        assert r.returncode in (0, 3) and os.path.exists(path), r.stdout + r.stderr
        ELASTIC = path
    return ELASTIC


class PlotRunElastic(FigureChecks):
    def test_actual_and_commanded_tensions_slack_and_trolley_commands(self):
        with wr.open(elastic_study()) as res:
            run = res["run-00001"]  # robust, sampled: slack within 0.05 s
            fig = plot_run.run_figure(run)
            tension, command = run.series("tension"), run.series("tension_cmd")
            trolley, trolley_cmd = run.series("trolley"), run.series("trolley_cmd")
            travel = run.parameter("geometry/rail_travel")
            ev = run.events()
        axes = self.check_figure(fig, "run-00001: robust/sampled [plant_limit]")
        self.assertEqual(len(axes), 4)
        top = axes[0]
        self.assertEqual(top.get_ylabel(), "actual tension t_i (N)")
        self.assertGreaterEqual(float(tension.values.min()), 0.0)  # a rope never pushes
        lines = data_lines(top)
        self.assertEqual(len(lines), 6)
        for j in range(3):
            np.testing.assert_array_equal(lines[j].get_ydata(), tension.values[:, j])
            np.testing.assert_array_equal(lines[3 + j].get_ydata(), command.values[:, j])
            self.assertEqual(lines[3 + j].get_drawstyle(), "steps-post")  # held commands
        slack = ev[ev["kind"] == "slack"]
        self.assertGreater(len(slack), 0)
        marks = markers(top, "v")
        went_slack = sorted(set(int(i) for i in slack["index"]))
        self.assertEqual(len(marks), len(went_slack))
        for m, j in zip(marks, went_slack):
            self.assertEqual(float(m.get_xdata()[0]), float(slack[slack["index"] == j]["t"].iloc[0]))
            self.assertEqual(float(m.get_ydata()[0]), 0.0)
        for j, ax in enumerate(axes[1:]):
            curves = data_lines(ax)
            np.testing.assert_array_equal(curves[0].get_ydata(), trolley.values[:, j])
            np.testing.assert_array_equal(curves[1].get_ydata(), trolley_cmd.values[:, j])
            self.assertEqual(len(hlines_at(ax, travel[j, 0])), 1, "no line at λmin")
            self.assertEqual(len(hlines_at(ax, travel[j, 1])), 1, "no line at λmax")
        self.assertIn("slack events", fig._suptitle.get_text())

    def test_a_taut_run_and_a_time_window(self):
        with wr.open(elastic_study()) as res:
            run = res["run-00000"]  # adaptive, sampled: every wire taut
            fig = plot_run.run_figure(run, window=(4.0, 4.05))
            tension = run.series("tension")
        axes = self.check_figure(fig, "run-00000: adaptive/sampled")
        self.assertIn("every wire taut", fig._suptitle.get_text())
        self.assertEqual(sum(len(markers(ax, "v")) for ax in axes), 0)
        inside = (tension.t >= 4.0) & (tension.t <= 4.05)
        for ax in axes:
            self.assertEqual(ax.get_xlim(), (4.0, 4.05))
        np.testing.assert_array_equal(data_lines(axes[0])[0].get_ydata(), tension.values[inside, 0])
        lo, hi = axes[0].get_ylim()
        self.assertGreater(lo, 0.0)  # the window's own range: zero is not forced in
        self.assertLessEqual(lo, float(tension.values[inside].min()))
        self.assertGreaterEqual(hi, float(tension.values[inside].max()))

    def test_script_writes_the_window_png(self):
        path = elastic_study()
        r = subprocess.run([sys.executable, os.path.join(fixture.SCRIPTS, "plot_run.py"), path,
                            "--run", "run-00000", "--time", "4", "4.05", "-o", STUDY.file("e")],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout.split(), [STUDY.file("e/rigsmall-run-00000-limits-4-4.05.png")])


class TheChecksThemselves(FigureChecks):
    """The figure checks fail on figures that break the rules (so they can fail at all)."""

    def bad_figure(self, legend_inside=False, same_colour=False, unitless=False):
        fig, axes, legend_ax = wp.grid_with_legend(6.0, 4.0, 1, 1, ["a", "b"])
        ax = axes[0][0]
        a = ax.plot([0, 1], [0, 1], color="C0")
        b = ax.plot([0, 1], [1, 0], color="C0" if same_colour else "C1")
        ax.set_xlabel("time" if unitless else "time (s)")
        ax.set_ylabel("tension (N)")
        if legend_inside:
            ax.legend(a + b, ["a", "b"], loc="center")
        else:
            wp.put_legend(legend_ax, a + b, ["a", "b"])
        wp.title(fig, "run-00000: test")
        return fig

    def test_a_good_figure_passes(self):
        self.check_figure(self.bad_figure(), "run-00000: test")

    def test_each_broken_rule_is_caught(self):
        for broken in ("legend_inside", "same_colour", "unitless"):
            with self.subTest(broken=broken), self.assertRaises(AssertionError):
                self.check_figure(self.bad_figure(**{broken: True}), "run-00000: test")
        with self.assertRaises(AssertionError):
            self.check_figure(self.bad_figure(), "run-00001: test")


class Palette(unittest.TestCase):
    def test_distinct_colours_never_repeat(self):
        for n in (1, 7, 10, 11, 15, 20, 21, 60):
            colours = [to_rgba(c) for c in wp.distinct_colours(n)]
            self.assertEqual(len(set(colours)), n, n)

    def test_long_titles_are_wrapped_to_the_figure(self):
        text = ", ".join(f"controller.robust_bounds.bound.key{i}=123.456" for i in range(8))
        wrapped = wp.wrap(text, 8.0)
        self.assertGreater(wrapped.count("\n"), 1)
        self.assertLessEqual(max(len(l) for l in wrapped.split("\n")), int(8 * 72 / (0.55 * 11)))


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1] + sys.argv[1:])
