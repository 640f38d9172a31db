#!/usr/bin/python3
"""Compare two wiresim result files bit for bit.

Usage: compare_results.py A.h5 B.h5

Every object (group, dataset), every attribute and every compound column of A must be in B with
the same bytes, and B must have nothing A lacks, except what records when and how a file was
made: the attributes and compound columns named wall_time, created, command_line and
git_revision (the same list as tests/test_golden.cpp). Exit 0 when the files match, 1 with one
line per difference, 2 on bad usage. Used by the MPI and Slurm tests (an MPI or sharded study
must give the single-process file).
"""
import sys

import h5py
import numpy as np

IGNORED = {"wall_time", "created", "command_line", "git_revision"}


def objects(f):
    out = {"/": f}
    f.visititems(lambda name, obj: out.__setitem__("/" + name, obj))
    return out


def strip(value):
    """A dataset's or attribute's value without the ignored compound columns, as bytes."""
    arr = np.asarray(value)
    if arr.dtype.names:
        keep = [n for n in arr.dtype.names if n not in IGNORED]
        arr = arr[keep] if keep else np.zeros(0)
        # Field by field: a sub-view keeps the padding of the full dtype.
        return [(n, np.ascontiguousarray(arr[n]).tobytes(), arr[n].shape) for n in keep]
    if arr.dtype.kind == "O":  # variable-length strings
        return [("", repr(arr.tolist()).encode(), arr.shape)]
    return [("", np.ascontiguousarray(arr).tobytes(), arr.shape)]


def compare(a_path, b_path):
    diffs = []
    with h5py.File(a_path, "r") as fa, h5py.File(b_path, "r") as fb:
        oa, ob = objects(fa), objects(fb)
        for p in sorted(set(ob) - set(oa)):
            diffs.append(f"{p}: only in {b_path}")
        for p in sorted(oa):
            if p not in ob:
                diffs.append(f"{p}: only in {a_path}")
                continue
            a, b = oa[p], ob[p]
            if type(a) is not type(b):
                diffs.append(f"{p}: a {type(a).__name__} against a {type(b).__name__}")
                continue
            if isinstance(a, h5py.Dataset) and strip(a[()]) != strip(b[()]):
                diffs.append(f"{p}: values differ")
            na = {n for n in a.attrs if n not in IGNORED}
            nb = {n for n in b.attrs if n not in IGNORED}
            for n in sorted(na ^ nb):
                diffs.append(f"{p}@{n}: only in {a_path if n in na else b_path}")
            for n in sorted(na & nb):
                if strip(a.attrs[n]) != strip(b.attrs[n]):
                    diffs.append(f"{p}@{n}: values differ")
    return diffs


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    diffs = compare(argv[1], argv[2])
    for d in diffs:
        print(d)
    if not diffs:
        print(f"{argv[1]} and {argv[2]} match")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
