#!/usr/bin/python3
"""scripts/wiresim_results.py on a study file written by the freshly built wiresim: the summary
with str columns, runs picked by swept values, series with one unit per column, one-based
labels beside zero-based indices, and the command line."""

import os
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fixture  # noqa: E402

import h5py  # noqa: E402
import numpy as np  # noqa: E402

import wiresim_results as wr  # noqa: E402

STUDY = None


def setUpModule():
    global STUDY
    STUDY = fixture.SmallStudy()


def tearDownModule():
    STUDY.cleanup()


class Summary(unittest.TestCase):
    def test_string_columns_are_str_and_numbers_are_the_files_exactly(self):
        with wr.open(STUDY.path) as res:
            df = res.summary
            raw = res.summary_array()
        self.assertEqual(len(df), 12)
        for column in ("id", "status", "message", "loads.model", "controller.kind",
                       "controller.sgn"):
            self.assertTrue(all(type(v) is str for v in df[column]), column)
        self.assertEqual(list(df["id"]), [f"run-{i:05d}" for i in range(12)])
        self.assertEqual(list(df["loads.model"]), ["gait"] * 6 + ["table"] * 6)
        for column in ("rms_position", "min_tension", "loads.body_weight", "solver_steps"):
            np.testing.assert_array_equal(df[column].to_numpy(), raw[column])

    def test_swept_keys_and_units_of_the_columns(self):
        with wr.open(STUDY.path) as res:
            self.assertEqual(res.swept_keys, ["loads.model", "loads.body_weight",
                                              "controller.kind", "controller.sgn"])
            units = res.summary.attrs["units"]
        self.assertEqual(units["loads.body_weight"], "N")
        self.assertEqual(units["rms_position"], "m")
        self.assertEqual(units["max_attitude_manoeuvre"], "rad")
        self.assertEqual(units["min_tension"], "N")
        self.assertEqual(units["min_tension_time"], "s")
        self.assertEqual(units["min_tension_wire"], "index")
        self.assertEqual(units["min_tension_wire_label"], "")
        self.assertEqual(units["solver_steps"], "count")
        self.assertEqual(units["wires_pulling"], "0/1")

    def test_format_3_columns_max_tension_and_the_elastic_figures(self):
        # max_tension_1..3 (N) is the greatest value of each wire's tension series (at least:
        # the summary also sees restarts between samples); the rig_* columns are NaN on the
        # ideal plant; every new column has its unit.
        with wr.open(STUDY.path) as res:
            self.assertEqual(res.provenance["format"], "wiresim-study-4")
            df = res.summary
            units = df.attrs["units"]
            for run_id in df["id"]:
                ten = res[run_id].series("tension")
                row = df[df["id"] == run_id].iloc[0]
                for j in (1, 2, 3):
                    self.assertGreaterEqual(row[f"max_tension_{j}"],
                                            ten.column(f"wire {j}").max())
                    if row["solver_restarts"] == 0:
                        self.assertEqual(row[f"max_tension_{j}"], ten.column(f"wire {j}").max())
        for j in (1, 2, 3):
            self.assertEqual(units[f"max_tension_{j}"], "N")
            self.assertEqual(units[f"rig_min_tension_{j}"], "N")
            self.assertEqual(units[f"rig_slack_time_{j}"], "s")
            self.assertEqual(units[f"rig_slack_events_{j}"], "count")
            self.assertEqual(units[f"rig_clipped_intervals_{j}"], "count")
            self.assertEqual(units[f"rig_stop_arrivals_{j}"], "count")
            self.assertEqual(units[f"rig_stop_time_{j}"], "s")
            self.assertEqual(units[f"trolley_max_{j}"], "m")
            for name in ("rig_min_tension", "rig_max_tension", "rig_slack_time",
                         "rig_slack_events", "rig_clipped_intervals", "rig_clipped_time",
                         "rig_stop_time", "rig_stop_arrivals"):
                self.assertTrue(df[f"{name}_{j}"].isna().all(), name)
        self.assertEqual(units["limits_ok"], "0/1")

    def test_one_based_wire_label_beside_the_zero_based_index(self):
        with wr.open(STUDY.path) as res:
            df = res.summary
        columns = list(df.columns)
        self.assertEqual(columns.index("min_tension_wire_label"),
                         columns.index("min_tension_wire") + 1)
        for index, label in zip(df["min_tension_wire"], df["min_tension_wire_label"]):
            self.assertEqual(label, f"wire {index + 1}")
        # The lifting table makes wire 3 (index 2) the one that pushes hardest (MODEL.md §9
        # layout: wire 3 carries the largest share of the vertical load).
        table = df[df["loads.model"] == "table"]
        self.assertTrue((table["min_tension"] < 0).all())
        self.assertEqual(set(table["min_tension_wire_label"]), {"wire 3"})


class PickingRuns(unittest.TestCase):
    def test_a_run_is_found_by_its_swept_values_in_every_spelling(self):
        expected = f"run-{fixture.run_index('table', 400.0, ('robust', 'filippov')):05d}"
        with wr.open(STUDY.path) as res:
            spellings = [
                res.run({"loads.model": "table", "loads.body_weight": 400,
                         "controller.kind": "robust", "controller.sgn": "filippov"}),
                res.run(model="table", body_weight=400.0, kind="robust", sgn="filippov"),
                res.run(loads_model="table", loads_body_weight="400", controller_kind="robust",
                        controller_sgn="filippov"),
            ]
            for run in spellings:
                self.assertEqual(run.id, expected)
                self.assertEqual(run.swept, {"loads.model": "table", "loads.body_weight": "400.0",
                                             "controller.kind": "robust",
                                             "controller.sgn": "filippov"})
                self.assertEqual(run.controller, "robust/filippov")
            self.assertEqual(res.select(kind="adaptive"),
                             [f"run-{i:05d}" for i in (0, 3, 6, 9)])

    def test_an_ambiguous_or_empty_choice_says_what_matched(self):
        with wr.open(STUDY.path) as res:
            with self.assertRaises(wr.ResultsError) as many:
                res.run(kind="robust")
            self.assertIn("8 runs", str(many.exception))
            with self.assertRaises(wr.ResultsError) as none:
                res.run(body_weight=800)
            self.assertIn("0 runs", str(none.exception))
            with self.assertRaises(wr.ResultsError) as bad:
                res.run(weight=400)
            self.assertIn("not a swept key", str(bad.exception))
            self.assertIn("loads.body_weight", str(bad.exception))
            with self.assertRaises(wr.ResultsError):
                res["run-00099"]


class Series(unittest.TestCase):
    def test_every_channel_has_one_unit_and_one_label_per_column(self):
        expected = {
            "t": ["s"], "q": fixture_pose(), "q_d": fixture_pose(), "e": fixture_pose(),
            "s": ["m/s"] * 3 + ["rad/s"] * 3, "k": ["N"] * 3 + ["N m"] * 3,
            "tension": ["N"] * 3, "trolley": ["m"] * 3, "length": ["m"] * 3, "u": ["N"] * 9,
            "sigma": ["1"] * 6, "cond_B": ["1"],
            "p_hat": ["kg", "N"] * 3 + ["N m"] * 3 + ["kg m^2"] * 9,  # paper18 (MODEL.md §6)
        }
        with wr.open(STUDY.path) as res:
            run = res["run-00001"]
            self.assertEqual(sorted(run.channels), sorted(expected))
            for name, units in expected.items():
                s = run.series(name)
                self.assertEqual(s.units, units, name)
                self.assertEqual(len(s.labels), s.width, name)
                self.assertEqual(len(set(s.labels)), s.width, name)
            self.assertEqual(run.series("tension").labels, ["wire 1", "wire 2", "wire 3"])
            self.assertEqual(run.series("trolley").labels,
                             ["trolley 1", "trolley 2", "trolley 3"])
            self.assertEqual(run.series("e").labels, ["x", "y", "z", "roll", "pitch", "yaw"])
            self.assertEqual(run.series("u").labels[3:6], ["T2x", "T2y", "T2z"])
            self.assertEqual(run.series("p_hat").labels[:2], ["m_x", "f_dx"])

    def test_series_values_are_the_files_and_obey_e_equals_q_minus_q_d(self):
        with wr.open(STUDY.path) as res, h5py.File(STUDY.path, "r") as f:
            run = res["run-00004"]
            e, q, qd = run.series("e"), run.series("q"), run.series("q_d")
            np.testing.assert_array_equal(e.values, f["runs/run-00004/series/e"][()])
            np.testing.assert_array_equal(e.t, f["runs/run-00004/series/t"][()])
            np.testing.assert_allclose(e.values, q.values - qd.values, rtol=0, atol=1e-12)
            tension = run.series("tension")
            self.assertEqual(tension.index_of("wire 3"), 2)
            np.testing.assert_array_equal(tension.column("wire 3"), tension.values[:, 2])
            frame = tension.frame(with_units=True)
            self.assertEqual(list(frame.columns), ["wire 1 (N)", "wire 2 (N)", "wire 3 (N)"])
            np.testing.assert_array_equal(frame.index.to_numpy(), tension.t)
            # The run's trolley range brackets every recorded sample (summary vs series).
            lam = run.series("trolley").values
            a = run.attrs
            self.assertTrue(np.all(lam.min(axis=0) >= a["trolley_min"] - 1e-12))
            self.assertTrue(np.all(lam.max(axis=0) <= a["trolley_max"] + 1e-12))
            # The least recorded tension is never below the summary's (root-located) minimum.
            self.assertGreaterEqual(tension.values.min(), a["min_tension"] - 1e-9)

    def test_p_hat_labels_name_the_initial_estimates_of_both_layouts(self):
        # At t = 0 the adaptive controller's p_hat is the study's initial estimate (defaults,
        # docs/study-format.md): every mass 8 kg, f_d = (25, 0, 1050) N, tau_d = (25, 0, 0) N m,
        # J0 = 0.5 x diag(0.225, 0.225, 0.45) kg m^2. The labels must find each one.
        expected = {"kg": 8.0, "f_dx": 25.0, "f_dy": 0.0, "f_dz": 1050.0, "tau_dx": 25.0,
                    "tau_dz": 0.0}
        inertia = {"11": 0.1125, "22": 0.1125, "33": 0.225, "12": 0.0, "23": 0.0}
        with wr.open(STUDY.path) as res:
            p = res["run-00000"].series("p_hat")  # paper18
        for label in ("m_x", "m_y", "m_z"):
            self.assertEqual((p.unit_of(label), p.column(label)[0]), ("kg", expected["kg"]))
        for label in ("f_dx", "f_dy", "f_dz"):
            self.assertEqual((p.unit_of(label), p.column(label)[0]), ("N", expected[label]))
        self.assertEqual((p.unit_of("tau_dx"), p.column("tau_dx")[0]), ("N m", 25.0))
        for ij, v in inertia.items():
            self.assertEqual((p.unit_of("J0_" + ij), p.column("J0_" + ij)[0]), ("kg m^2", v))

        d = tempfile.mkdtemp(dir=STUDY.dir)
        study = os.path.join(d, "m13.toml")
        with open(study, "w") as f:
            f.write('[study]\nname = "m13"\n[reference]\nstart = [0.5, 1, 1, 0, 0, 0]\n'
                    'goal = [0.7, 1.2, 1, 0, 0, 0.1]\nduration = 0.5\n'
                    '[controller]\nlayout = "minimal13"\n[solver]\nhorizon = 0.5\n')
        r = fixture.wiresim("run", study, "-o", os.path.join(d, "m13.h5"), "-q")
        self.assertEqual(r.returncode, 0, r.stderr)
        with wr.open(os.path.join(d, "m13.h5")) as res:
            p = res[0].series("p_hat")
        self.assertEqual(p.width, 13)
        self.assertEqual((p.unit_of("m"), p.column("m")[0]), ("kg", 8.0))
        self.assertEqual((p.unit_of("f_dz"), p.column("f_dz")[0]), ("N", 1050.0))
        self.assertEqual((p.unit_of("tau_dx"), p.column("tau_dx")[0]), ("N m", 25.0))
        for label, v in (("J0_xx", 0.1125), ("J0_yy", 0.1125), ("J0_zz", 0.225), ("J0_xy", 0)):
            self.assertEqual((p.unit_of(label), p.column(label)[0]), ("kg m^2", v))

    def test_the_files_unit_attribute_has_one_unit_per_column(self):
        # Format 3: the attribute itself, not only the reader, has one unit per column.
        import h5py
        with h5py.File(STUDY.path, "r") as f:
            series = f["runs/run-00000/series"]
            for name in series:
                ds = series[name]
                width = ds.shape[1] if ds.ndim > 1 else 1
                parts = [u.strip() for u in wr.text(ds.attrs["unit"]).split(",")]
                self.assertEqual(len(parts), width, name)
            self.assertEqual(wr.text(series["tension"].attrs["unit"]), "N, N, N")
            self.assertEqual(len(wr.text(series["u"].attrs["unit"]).split(",")), 9)

    def test_units_of_either_form_are_split_into_one_per_column(self):
        self.assertEqual(wr.split_units("N", 3), ["N", "N", "N"])
        self.assertEqual(wr.split_units("N, N, N", 3), ["N", "N", "N"])
        self.assertEqual(wr.split_units("m, m, m, rad, rad, rad", 6), fixture_pose())
        self.assertIsNone(wr.split_units("layout order (kg, N, N m, kg m^2)", 18))

    def test_events_carry_a_one_based_label_beside_the_index(self):
        with wr.open(STUDY.path) as res:
            ev = res[f"run-{fixture.run_index('table', 400.0, ('adaptive', 'filippov')):05d}"] \
                .events()
        self.assertGreater(len(ev), 0)
        self.assertEqual(list(ev.columns), ["t", "kind", "index", "label", "value"])
        for kind, index, label in zip(ev["kind"], ev["index"], ev["label"]):
            if kind.startswith("wire"):
                self.assertEqual(label, f"wire {index + 1}")
            elif kind.startswith("trolley"):
                self.assertEqual(label, f"trolley {index + 1}")
            else:
                self.assertEqual(label, ["x", "y", "z", "roll", "pitch", "yaw"][index])
        self.assertIn("wire_push", set(ev["kind"]))


class CommandLine(unittest.TestCase):
    def script(self, *args):
        return subprocess.run([sys.executable, os.path.join(fixture.SCRIPTS,
                                                            "wiresim_results.py"), *args],
                              capture_output=True, text=True)

    def test_summary_where_and_series(self):
        r = self.script(STUDY.path, "--where", "kind=adaptive", "--where", "model=gait")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("run-00000", r.stdout)
        self.assertIn("run-00003", r.stdout)
        self.assertNotIn("run-00001", r.stdout)
        self.assertIn("loads.body_weight (N)", r.stdout)
        r = self.script(STUDY.path, "--run", "run-00006", "--series", "tension", "--csv")
        self.assertEqual(r.returncode, 0, r.stderr)
        lines = r.stdout.splitlines()
        self.assertEqual(lines[0], "t (s),wire 1 (N),wire 2 (N),wire 3 (N)")
        with wr.open(STUDY.path) as res:
            values = res["run-00006"].series("tension").values
        first = [float(x) for x in lines[1].split(",")]
        self.assertEqual(first[1:], list(values[0]))  # %.17g: exact round trip

    def test_bad_key_is_an_error_with_exit_2(self):
        r = self.script(STUDY.path, "--where", "colour=red")
        self.assertEqual(r.returncode, 2)
        self.assertIn("'colour' is not a swept key", r.stderr)


def fixture_pose():
    return ["m", "m", "m", "rad", "rad", "rad"]


if __name__ == "__main__":
    unittest.main()
