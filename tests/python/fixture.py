"""Shared set-up of the Python tests: a small study run with the freshly built wiresim.

CTest passes the binary in WIRESIM_BINARY and the source tree in WIRESIM_SOURCE_DIR
(tests/CMakeLists.txt). The study (12 runs, about a second): loads.model (gait, a table that
lifts the body so that every wire would push) x loads.body_weight (400, 1200 N) x three
controllers, 2.5 s, every channel recorded.
"""

import os
import shutil
import subprocess
import sys
import tempfile

SOURCE = os.environ.get("WIRESIM_SOURCE_DIR",
                        os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
                            __file__)))))
BINARY = os.environ.get("WIRESIM_BINARY", os.path.join(SOURCE, "build", "wiresim"))
SCRIPTS = os.path.join(SOURCE, "scripts")
sys.path.insert(0, SCRIPTS)

os.environ.setdefault("MPLBACKEND", "Agg")

ALL_CHANNELS = ["q", "q_d", "e", "s", "sigma", "k", "p_hat", "u", "tension", "trolley",
                "length", "cond_B"]

STUDY = """\
[study]
name = "small"
[geometry]
file = "{rails}"
[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]
goal = [5.0, 6.0, 1.0, 0.1, 0.3, 0.7]
duration = 2.0
[loads]
model = "gait"
cadence = 1.8
table = "up.csv"
[solver]
horizon = 2.5
[output]
interval = 0.01
channels = [{channels}]
[[sweep]]
key = "loads.model"
values = ["gait", "table"]
[[sweep]]
key = "loads.body_weight"
values = [400.0, 1200.0]
[[sweep]]
keys = ["controller.kind", "controller.sgn"]
values = [["adaptive", "filippov"], ["robust", "filippov"], ["robust", "boundary_layer"]]
"""

# Axis values in sweep order (the last axis is the fastest): run index = 6 m + 3 w + c.
MODELS = ["gait", "table"]
WEIGHTS = [400.0, 1200.0]
CONTROLLERS = [("adaptive", "filippov"), ("robust", "filippov"), ("robust", "boundary_layer")]


def run_index(model, weight, controller):
    return 6 * MODELS.index(model) + 3 * WEIGHTS.index(weight) + CONTROLLERS.index(controller)


def wiresim(*args, cwd=None):
    """Runs the wiresim binary; returns the CompletedProcess (text)."""
    if not os.path.exists(BINARY):
        raise RuntimeError(f"no wiresim binary at {BINARY}: set WIRESIM_BINARY")
    return subprocess.run([BINARY, *args], cwd=cwd, capture_output=True, text=True, timeout=600)


class SmallStudy:
    """A temporary directory holding small.h5 (the study above), removed by cleanup()."""

    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix="wiresim-py-")
        with open(os.path.join(self.dir, "up.csv"), "w") as f:
            f.write("t,fx,fy,fz,tx,ty,tz\n0,0,0,-500,0,0,0\n10,0,0,-500,0,0,0\n")
        study = os.path.join(self.dir, "small.toml")
        with open(study, "w") as f:
            f.write(STUDY.format(rails=os.path.join(SOURCE, "data", "paper_rails.toml"),
                                 channels=", ".join(f'"{c}"' for c in ALL_CHANNELS)))
        self.path = os.path.join(self.dir, "small.h5")
        r = wiresim("run", study, "-o", self.path, "-q", "-j", "1")
        if r.returncode != 0:
            raise RuntimeError(f"wiresim run failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")

    def file(self, name):
        return os.path.join(self.dir, name)

    def cleanup(self):
        shutil.rmtree(self.dir, ignore_errors=True)
