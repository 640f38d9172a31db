#!/usr/bin/python3
"""The Python examples of docs/results-format.md ("Reading it") run on the quickstart's own file
(results/paper.h5 from `wiresim run -o results/paper.h5`, run from a directory that has the
repository's scripts/ beside it) and print what the page shows: every word exactly, every
number in its place (the numbers themselves move with the engine, so only their count and
position are compared; run ids, column names, units and labels are words)."""

import os
import re
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fixture  # noqa: E402

DOC = os.path.join(fixture.SOURCE, "docs", "results-format.md")
NUMBER = re.compile(r"^[-+(\[]*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?[)\],:]*$")
HASH = re.compile(r"^[0-9a-f]{16}$")


def examples():
    """[(python source, expected output)] of the section 'Reading it'."""
    with open(DOC, encoding="utf-8") as f:
        text = f.read()
    section = text[text.index("\n## Reading it"):]
    section = section[:section.index("\n## ", 1)]
    blocks = re.findall(r"```(\w*)\n(.*?)```", section, flags=re.S)
    out = []
    for i, (lang, body) in enumerate(blocks):
        if lang == "python":
            expected = blocks[i + 1][1] if i + 1 < len(blocks) and blocks[i + 1][0] == "" else None
            out.append((body, expected))
    return out


def shape(text):
    """Words as they are, numbers (and the 16-digit study hash) as '#'."""
    tokens = []
    for line in text.strip().splitlines():
        for token in line.split():
            tokens.append("#" if NUMBER.match(token) or HASH.match(token) else token)
    return tokens


class DocsExamples(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory(prefix="wiresim-doc-")
        cls.dir = cls.tmp.name
        os.symlink(fixture.SCRIPTS, os.path.join(cls.dir, "scripts"))
        r = fixture.wiresim("run", "-o", "results/paper.h5", "-q", cwd=cls.dir)
        if r.returncode != 0:
            raise RuntimeError(f"wiresim run failed: {r.stdout}\n{r.stderr}")

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_every_python_example_runs_and_prints_what_the_page_shows(self):
        found = examples()
        self.assertGreaterEqual(len(found), 3)  # the reader, h5py + pandas, numpy only
        self.assertIn("import wiresim_results as wr", found[0][0])
        for k, (source, expected) in enumerate(found):
            r = subprocess.run([sys.executable, "-c", source], cwd=self.dir,
                               capture_output=True, text=True, timeout=120)
            self.assertEqual(r.returncode, 0, f"example {k + 1}:\n{source}\n{r.stderr}")
            self.assertIsNotNone(expected, f"example {k + 1} shows no output")
            self.assertEqual(shape(r.stdout), shape(expected),
                             f"example {k + 1} prints\n{r.stdout}\nthe page shows\n{expected}")


if __name__ == "__main__":
    unittest.main()
