#!/usr/bin/python3
"""Read a wiresim study file (HDF5): the summary, a run picked by its swept values, its series.

    /usr/bin/python3 scripts/wiresim_results.py RESULTS.h5                  # summary table
    /usr/bin/python3 scripts/wiresim_results.py RESULTS.h5 --csv            # all of it, as CSV
    /usr/bin/python3 scripts/wiresim_results.py RESULTS.h5 --where controller.kind=robust
    /usr/bin/python3 scripts/wiresim_results.py RESULTS.h5 --run run-00001 --series tension

As a module (put scripts/ on sys.path, or copy the file; it needs only Debian's python3-h5py,
python3-numpy and python3-pandas, i.e. /usr/bin/python3):

    import wiresim_results as wr
    with wr.open("results/paper.h5") as res:
        res.summary                          # pandas DataFrame, string columns as str
        run = res.run(kind="robust")         # the one run whose swept values match
        ten = run.series("tension")          # values, units (one per column), labels
        ten.frame()                          # DataFrame indexed by t, columns "wire 1" ...
        run.events()                         # events, with a one-based `label` beside `index`

Indices in the file are zero-based (wire 0 is the paper's wire 1); this reader keeps them and
adds one-based labels ("wire 1", "trolley 3", "x", "roll", "m_x") beside them. Layout of the
file: docs/results-format.md.
"""

import argparse
import re
import sys

import h5py
import numpy as np

try:
    import pandas as pd
except ImportError:  # the module works without pandas, except for DataFrames
    pd = None

__all__ = ["open", "Results", "Run", "Series", "ResultsError", "unit_of_column", "unit_of_key"]

POSE = ("x", "y", "z", "roll", "pitch", "yaw")
POSE_UNITS = ("m", "m", "m", "rad", "rad", "rad")

# Parameter names and units of the two layouts (regressor.cpp, MODEL.md §6).
LAYOUTS = {
    "paper18": (
        ["m_x", "f_dx", "m_y", "f_dy", "m_z", "f_dz", "tau_dx", "tau_dy", "tau_dz"]
        + [f"J0_{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)],
        ["kg", "N"] * 3 + ["N m"] * 3 + ["kg m^2"] * 9,
    ),
    "minimal13": (
        ["m", "J0_xx", "J0_yy", "J0_zz", "J0_xy", "J0_xz", "J0_yz",
         "f_dx", "f_dy", "f_dz", "tau_dx", "tau_dy", "tau_dz"],
        ["kg"] + ["kg m^2"] * 6 + ["N"] * 3 + ["N m"] * 3,
    ),
}

# Units of the study keys that are commonly swept (docs/study-format.md); "1" = dimensionless.
KEY_UNITS = {
    "body.mass": "kg",
    "body.inertia": "kg m^2",
    "reference.duration": "s",
    "loads.body_weight": "N",
    "loads.cadence": "steps/s",
    "loads.level": "1",
    "controller.sample_rate": "Hz",
    "controller.gain_smoothing": "1",
    "controller.sliding_stabilisation": "1/s",
    "controller.lambda": "1/s",
    "controller.boundary_layer": "m/s, rad/s",
    "controller.kd.position": "N s/m",
    "controller.kd.attitude": "N m s/rad",
    "controller.eta.position": "N",
    "controller.eta.attitude": "N m",
    "controller.lambda.position": "1/s",
    "controller.lambda.attitude": "1/s",
    "controller.boundary_layer.position": "m/s",
    "controller.boundary_layer.attitude": "rad/s",
    "controller.adaptation_rate.mass": "1",
    "controller.adaptation_rate.force": "1",
    "controller.adaptation_rate.torque": "1",
    "controller.adaptation_rate.inertia": "1",
    "controller.initial_estimate.mass": "kg",
    "controller.initial_estimate.inertia_fraction": "1",
    "controller.robust_bounds.bound.mass": "kg",
    "controller.robust_bounds.nominal.mass": "kg",
    "solver.rtol": "1",
    "solver.atol": "1",
    "solver.horizon": "s",
    "solver.max_step": "s",
    "solver.sliding_tolerance": "m/s, rad/s",
    "solver.chattering_window": "s",
    "output.interval": "s",
}

# Units of the /summary columns (docs/results-format.md). Columns not listed are looked up by
# the rules in unit_of_column().
SUMMARY_UNITS = {
    "t_end": "s",
    "min_tension": "N",
    "min_tension_time": "s",
    "worst_bound_ratio": "1",
    "worst_condition": "1",
    "sliding_time_total": "s",
    "solver_last_step": "s",
    "wall_time": "s",
}


# Units of the per-wire and per-trolley /summary columns NAME_1..NAME_3 (one-based in the name;
# format 2: trolley extents; format 3: max_tension and the elastic plant's rig_* figures, NaN on
# the ideal plant).
PER_INDEX_UNITS = {
    "trolley_min": "m",
    "trolley_max": "m",
    "max_tension": "N",
    "rig_min_tension": "N",
    "rig_max_tension": "N",
    "rig_slack_time": "s",
    "rig_slack_events": "count",
    "rig_clipped_intervals": "count",
    "rig_clipped_time": "s",
    "rig_unrealisable_intervals": "count",
    "rig_stop_time": "s",
    "rig_stop_arrivals": "count",
}


class ResultsError(Exception):
    """A file, run, series or key that is not there; the message says what is."""


def text(value):
    """An HDF5 string (str, bytes or a numpy scalar of either) as str."""
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode("utf-8", "replace")
    return str(value)


def unit_of_key(key):
    """The unit of a study key ("N" for loads.body_weight), "" for strings and unknown keys."""
    return KEY_UNITS.get(key, "")


def unit_of_column(name):
    """The unit of a /summary column: "m", "rad", "N", "s", "1" (a ratio), "count", "0/1"
    (flags), "index" (zero-based indices) or, for a swept key, the key's unit ("" if unknown)."""
    if name in SUMMARY_UNITS:
        return SUMMARY_UNITS[name]
    if name.endswith("_label") or name in ("id", "status", "message", "limits"):
        return ""
    per_index = re.fullmatch(r"(.+)_([123])", name)
    if per_index and per_index.group(1) in PER_INDEX_UNITS:
        return PER_INDEX_UNITS[per_index.group(1)]
    if "." in name:
        return unit_of_key(name)
    if "position" in name:
        return "m"
    if "attitude" in name:
        return "rad"
    if name.startswith("trolley_") and name not in ("trolleys_on_rails",):
        return "m"  # trolley_min_1 ... (per-trolley positions)
    if "tension" in name and not name.endswith(("_wire", "_time")):
        return "N"
    if name.endswith("_time"):
        return "s"
    if name in ("wires_pulling", "trolleys_on_rails", "loads_within_bounds", "pitch_ok",
                "projection_active", "limits_ok"):
        return "0/1"
    if name in ("index",) or name.endswith(("_wire", "_trolley")):
        return "index"
    if name in ("events", "projection_clips") or name.startswith("solver_"):
        return "count"
    return ""


def split_units(unit, width):
    """One unit per column from a `unit` attribute: "m, m, m" -> ["m", "m", "m"]. A single
    unit for several columns (the files of engine 0.1.0 say "N" for `tension`) is repeated."""
    parts = [p.strip() for p in text(unit).split(",")]
    if len(parts) == width:
        return parts
    if len(parts) == 1:
        return parts * width
    return None


def wire_label(index):
    return f"wire {int(index) + 1}"


def trolley_label(index):
    return f"trolley {int(index) + 1}"


def event_label(kind, index):
    """One-based label of an event's index: "wire 3", "trolley 1", or the component "roll"."""
    kind = text(kind)
    if kind.startswith("wire") or "slack" in kind:
        return wire_label(index)
    if kind.startswith("trolley") or "stop" in kind:
        return trolley_label(index)
    if 0 <= int(index) < 6:
        return POSE[int(index)]
    return f"#{int(index) + 1}"


def column_labels(name, width, layout=None):
    """Labels of a channel's columns: one-based wire and trolley numbers, pose components."""
    if name in ("tension", "length"):
        return [wire_label(i) for i in range(width)] if width == 3 else None
    if name == "trolley":
        return [trolley_label(i) for i in range(width)] if width == 3 else None
    if name == "u" and width == 9:
        return [f"T{i + 1}{c}" for i in range(3) for c in "xyz"]
    if name == "p_hat" and layout in LAYOUTS and len(LAYOUTS[layout][0]) == width:
        return list(LAYOUTS[layout][0])
    if width == 6 and name in ("q", "q_d", "e", "s", "sigma", "k"):
        return list(POSE)
    return None


class Series:
    """One recorded channel of a run: `values` (samples x width, or samples for width 1) on
    the time grid `t`, with one unit and one label per column."""

    def __init__(self, name, t, values, units, labels, description):
        self.name = name
        self.t = t
        self.values = values
        self.units = units
        self.labels = labels
        self.description = description

    @property
    def width(self):
        return 1 if self.values.ndim == 1 else self.values.shape[1]

    def index_of(self, label):
        """The zero-based column of a label ("wire 3" -> 2)."""
        try:
            return self.labels.index(label)
        except ValueError:
            raise ResultsError(f"series '{self.name}' has no column '{label}' "
                               f"(columns: {', '.join(self.labels)})") from None

    def column(self, which):
        """A column by zero-based index or by label."""
        j = self.index_of(which) if isinstance(which, str) else int(which)
        return self.values if self.values.ndim == 1 else self.values[:, j]

    def unit_of(self, which):
        j = self.index_of(which) if isinstance(which, str) else int(which)
        return self.units[j]

    def frame(self, with_units=False):
        """A DataFrame indexed by t (s), one column per label ("wire 1 (N)" with units)."""
        _need_pandas()
        values = self.values.reshape(len(self.t), -1)
        names = [f"{l} ({u})" if with_units else l for l, u in zip(self.labels, self.units)]
        df = pd.DataFrame(values, index=pd.Index(self.t, name="t"), columns=names)
        df.attrs["units"] = dict(zip(names, self.units))
        df.attrs["name"] = self.name
        return df

    def __repr__(self):
        return (f"Series({self.name!r}, {len(self.t)} samples, columns "
                f"{', '.join(f'{l} [{u}]' for l, u in zip(self.labels, self.units))})")


class Run:
    """One run group /runs/<id>: its summary attributes, swept values, parameters, series."""

    def __init__(self, results, group):
        self._results = results
        self._group = group
        self.id = text(group.attrs.get("id", group.name.rsplit("/", 1)[-1]))

    @property
    def attrs(self):
        """Every attribute of the run group (its summary), strings as str."""
        return {k: (text(v) if isinstance(v, (bytes, np.bytes_, str)) else v)
                for k, v in self._group.attrs.items()}

    @property
    def index(self):
        return int(self._group.attrs["index"])

    @property
    def status(self):
        return text(self._group.attrs.get("status", ""))

    @property
    def message(self):
        return text(self._group.attrs.get("message", ""))

    @property
    def swept(self):
        """{key: value} of the run's swept values, as the study file wrote them (str)."""
        params = self._group.get("parameters")
        if params is None:
            return {}
        pairs = [text(s).partition("=") for s in np.atleast_1d(params.attrs.get("swept", []))]
        return {k: v for k, _, v in pairs}

    def parameter(self, path):
        """A resolved parameter: "controller/kind" (an attribute) or "geometry/rail_travel"
        (a dataset), relative to /runs/<id>/parameters."""
        group_path, _, name = path.rpartition("/")
        params = self._group["parameters"]
        where = params[group_path] if group_path else params
        if name in where.attrs:
            v = where.attrs[name]
            return text(v) if isinstance(v, (bytes, np.bytes_, str)) else v
        if name in where and isinstance(where[name], h5py.Dataset):
            return where[name][()]
        raise ResultsError(f"{self._results.path}: {self.id} has no parameter '{path}'")

    @property
    def controller(self):
        """The controller as `wiresim run` prints it: adaptive, robust/filippov, robust/layer,
        robust/sampled, adaptive/sampled."""
        try:
            kind = self.parameter("controller/kind")
            realisation = self.parameter("controller/realisation")
        except (KeyError, ResultsError):
            return self.swept.get("controller.kind", "?")
        if realisation == "sampled":
            return f"{kind}/sampled"
        if kind == "robust":
            return "robust/layer" if realisation == "boundary_layer" else "robust/filippov"
        return kind

    @property
    def limits_broken(self):
        """The physical limits the run broke: "wires" (a wire would push), "trolleys" (a
        trolley left its travel); empty when none."""
        a = self._group.attrs
        broken = []
        if "wires_pulling" in a and not a["wires_pulling"]:
            broken.append("wires")
        if "trolleys_on_rails" in a and not a["trolleys_on_rails"]:
            broken.append("trolleys")
        return broken

    @property
    def channels(self):
        return sorted(self._group["series"].keys()) if "series" in self._group else []

    def series(self, name):
        """Channel `name` as a Series with one unit and one label per column."""
        group = self._group.get("series")
        if group is None or name not in group:
            raise ResultsError(f"{self._results.path}: {self.id} has no series '{name}' "
                               f"(series: {', '.join(self.channels) or 'none'})")
        ds = group[name]
        values = ds[()]
        t = group["t"][()] if "t" in group else np.arange(values.shape[0], dtype=float)
        width = 1 if values.ndim == 1 else values.shape[1]
        layout = None
        if name == "p_hat":
            try:
                layout = self.parameter("controller/layout")
            except (KeyError, ResultsError):
                layout = None
        units = split_units(ds.attrs.get("unit", ""), width)
        if units is None and name == "p_hat" and layout in LAYOUTS:
            units = list(LAYOUTS[layout][1])  # "layout order (kg, N, N m, kg m^2)"
        if units is None:
            units = [text(ds.attrs.get("unit", ""))] * width
        labels = column_labels(name, width, layout) or (
            [name] if width == 1 else [f"{name}[{j}]" for j in range(width)])
        return Series(name, t, values, units, labels, text(ds.attrs.get("description", "")))

    def events(self):
        """The run's events as a DataFrame (t, kind, index, label, value): `index` zero-based
        as in the file, `label` one-based ("wire 3") or the component ("roll")."""
        _need_pandas()
        table = self._group["events"][()] if "events" in self._group else None
        if table is None or table.shape[0] == 0:
            return pd.DataFrame({"t": [], "kind": [], "index": [], "label": [], "value": []})
        df = pd.DataFrame(table)
        df["kind"] = [text(k) for k in df["kind"]]
        df.insert(list(df.columns).index("index") + 1, "label",
                  [event_label(k, i) for k, i in zip(df["kind"], df["index"])])
        return df

    def __repr__(self):
        swept = ", ".join(f"{k}={v}" for k, v in self.swept.items())
        return f"Run({self.id}{': ' + swept if swept else ''}; {self.status})"


class Results:
    """An open study file. Use as a context manager, or call close()."""

    def __init__(self, path):
        self.path = path
        try:
            self._file = h5py.File(path, "r")
        except OSError as e:
            raise ResultsError(f"{path}: cannot open it as HDF5 ({e})") from None
        if "runs" not in self._file:
            self._file.close()
            raise ResultsError(f"{path}: no /runs group: not a wiresim study file")
        self._summary = None

    def close(self):
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def file(self):
        """The underlying h5py.File, for anything this reader does not cover."""
        return self._file

    @property
    def provenance(self):
        """The root attributes: format, study_path, study_text, engine_version, ..."""
        return {k: (text(v) if isinstance(v, (bytes, np.bytes_, str)) else v)
                for k, v in self._file.attrs.items()}

    @property
    def swept_keys(self):
        if "summary" in self._file and "swept_keys" in self._file["summary"].attrs:
            return [text(k) for k in np.atleast_1d(self._file["summary"].attrs["swept_keys"])]
        if "summary" in self._file:
            return [n for n in self._file["summary"].dtype.names if "." in n]
        return []

    def summary_array(self):
        """/summary as the numpy structured array h5py returns (string columns as bytes)."""
        if "summary" not in self._file:
            raise ResultsError(f"{self.path}: no /summary table: not an assembled study file")
        return self._file["summary"][()]

    @property
    def summary(self):
        """/summary as a DataFrame: string columns decoded to str; beside every zero-based
        wire or trolley index column (min_tension_wire) a one-based label column
        (min_tension_wire_label = "wire 3"). df.attrs["units"] maps columns to units."""
        _need_pandas()
        if self._summary is None:
            table = self.summary_array()
            df = pd.DataFrame(table)
            for name in table.dtype.names:
                if table.dtype[name].kind in ("S", "O", "U"):
                    df[name] = [text(v) for v in table[name]]
            for name in list(df.columns):
                if table.dtype[name].kind in "iu" and name.endswith(("_wire", "_trolley")):
                    label = wire_label if name.endswith("_wire") else trolley_label
                    df.insert(list(df.columns).index(name) + 1, name + "_label",
                              [label(i) if i >= 0 else "" for i in df[name]])
            df.attrs["units"] = {c: unit_of_column(c) for c in df.columns}
            df.attrs["swept_keys"] = self.swept_keys
            self._summary = df
        return self._summary.copy()

    @property
    def ids(self):
        if "summary" in self._file:
            return [text(x) for x in self._file["summary"]["id"]]
        return sorted(self._file["runs"].keys())

    def __iter__(self):
        return (self[i] for i in self.ids)

    def __len__(self):
        return len(self.ids)

    def __getitem__(self, run_id):
        if isinstance(run_id, int):
            run_id = f"run-{run_id:05d}"
        if run_id not in self._file["runs"]:
            more = " ..." if len(self) > 5 else ""
            raise ResultsError(f"{self.path}: no run '{run_id}' "
                               f"(runs: {', '.join(self.ids[:5])}{more})")
        return Run(self, self._file["runs"][run_id])

    def resolve_key(self, name):
        """A swept key from its dotted name, its name with '_' for '.' (loads_body_weight), or
        its last part when that is unambiguous (body_weight, kind)."""
        keys = self.swept_keys
        if name in keys:
            return name
        for k in keys:
            if k.replace(".", "_") == name:
                return k
        tails = [k for k in keys if k.rsplit(".", 1)[-1] == name]
        if len(tails) == 1:
            return tails[0]
        if len(tails) > 1:
            raise ResultsError(f"{self.path}: '{name}' is ambiguous among the swept keys "
                               f"{', '.join(tails)}: give the whole key")
        raise ResultsError(f"{self.path}: '{name}' is not a swept key "
                           f"(swept keys: {', '.join(keys) or 'none'})")

    def select(self, where=None, **values):
        """Ids of the runs whose swept values match, in run order. `where` is a dict of dotted
        keys ({"controller.kind": "robust"}); keyword arguments use resolve_key's names
        (kind="robust", body_weight=800). Numbers compare with a relative tolerance of 1e-12."""
        conditions = dict(where or {})
        conditions.update(values)
        table = self.summary_array()
        mask = np.ones(table.shape[0], dtype=bool)
        for name, wanted in conditions.items():
            key = self.resolve_key(name)
            column = table[key]
            if column.dtype.kind == "f":
                try:
                    w = float(wanted)
                except (TypeError, ValueError):
                    raise ResultsError(f"{self.path}: {key} is numeric; '{wanted}' is not a "
                                       "number") from None
                mask &= np.isclose(column, w, rtol=1e-12, atol=0.0)
            else:
                mask &= np.array([text(v) == text(wanted) for v in column])
        return [text(x) for x in table["id"][mask]]

    def run(self, where=None, **values):
        """The one run whose swept values match (see select); an error says how many did."""
        ids = self.select(where, **values)
        if len(ids) != 1:
            described = ", ".join(f"{k}={v}" for k, v in {**(where or {}), **values}.items())
            choices = ""
            if len(ids) > 1:
                choices = f": {', '.join(ids[:8])}{' ...' if len(ids) > 8 else ''}"
            raise ResultsError(f"{self.path}: {len(ids)} runs have {described or 'no condition'}"
                               f"{choices}; the swept keys are {', '.join(self.swept_keys)}")
        return self[ids[0]]

    def runs(self, where=None, **values):
        return [self[i] for i in self.select(where, **values)]


def open(path):  # noqa: A001  (the module's natural entry point: wiresim_results.open)
    """Open a study file for reading (a Results; use `with`)."""
    return Results(path)


def _need_pandas():
    if pd is None:
        raise ResultsError("this needs pandas: apt-get install python3-pandas, and use "
                           "/usr/bin/python3")


# ---------------------------------------------------------------------------------------------
# Command line.

DEFAULT_COLUMNS = ("status", "rms_position", "max_position", "rms_attitude", "max_attitude",
                   "min_tension", "min_tension_wire_label", "wires_pulling", "trolleys_on_rails")


def _condition(text_):
    key, eq, value = text_.partition("=")
    if not eq or not key:
        raise argparse.ArgumentTypeError(f"'{text_}' is not KEY=VALUE")
    return key, value


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Read a wiresim study file: summary, runs, series (docs/results-format.md)")
    parser.add_argument("results", help="a wiresim study file (HDF5)")
    parser.add_argument("--where", type=_condition, action="append", default=[],
                        metavar="KEY=VALUE", help="pick runs by swept values (repeatable)")
    parser.add_argument("--run", metavar="ID", help="one run by id (run-00003)")
    parser.add_argument("--series", metavar="NAME", help="print this series of the picked run")
    parser.add_argument("--events", action="store_true", help="print the picked run's events")
    parser.add_argument("--columns", help="comma-separated summary columns to show")
    parser.add_argument("--csv", action="store_true", help="write CSV (every column) to stdout")
    args = parser.parse_args(argv)

    try:
        with open(args.results) as res:
            if args.run or args.series or args.events:
                if args.run:
                    run = res[args.run]
                else:
                    run = res.run(dict(args.where))
                return _show_run(run, args)
            df = res.summary
            if args.where:
                df = df[df["id"].isin(res.select(dict(args.where)))]
            if args.csv:
                df.to_csv(sys.stdout, index=False, float_format="%.17g")
                return 0
            if args.columns:
                columns = [c.strip() for c in args.columns.split(",")]
                missing = [c for c in columns if c not in df.columns]
                if missing:
                    raise ResultsError(f"{args.results}: no summary column(s) "
                                       f"{', '.join(missing)}")
            else:
                columns = [c for c in DEFAULT_COLUMNS if c in df.columns]
            columns = ["id"] + res.swept_keys + [c for c in columns if c not in res.swept_keys
                                                 and c != "id"]
            units = df.attrs["units"]
            shown = df[columns].rename(columns={
                c: f"{c} ({units[c]})" for c in columns
                if units.get(c) not in ("", None, "index", "0/1", "count")})
            print(f"{args.results}: {res.provenance.get('format', '?')}, {len(df)} of "
                  f"{len(res)} runs")
            with pd.option_context("display.width", 200, "display.max_columns", 50):
                print(shown.to_string(index=False))
            return 0
    except ResultsError as e:
        print(f"wiresim_results: error: {e}", file=sys.stderr)
        return 2


def _show_run(run, args):
    if args.series:
        s = run.series(args.series)
        df = s.frame(with_units=True)
        df.index.name = "t (s)"
        if args.csv:
            df.to_csv(sys.stdout, float_format="%.17g")
        else:
            print(f"{run.id} {s.name}: {s.description}")
            print(df.to_string())
        return 0
    if args.events:
        ev = run.events()
        if args.csv:
            ev.to_csv(sys.stdout, index=False, float_format="%.17g")
        else:
            print(ev.to_string(index=False))
        return 0
    print(f"{run.id}: {run.status}{' (' + run.message + ')' if run.message else ''}")
    for k, v in run.swept.items():
        print(f"  {k} = {v}")
    print(f"  controller {run.controller}; limits broken: "
          f"{', '.join(run.limits_broken) or 'none'}")
    for name in run.channels:
        s = run.series(name)
        cols = ", ".join(f"{l} [{u}]" for l, u in zip(s.labels, s.units))
        print(f"  series {name:8s} {len(s.t):6d} samples: {cols}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
