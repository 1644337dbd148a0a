"""The trainer registry names trainers without importing them (issue 25): `accelcal --help` and
`accelcal calibrate --help` import no torch, the names and titles come from the entries, and
a trainer's module is imported when the trainer is looked up, where its Trainer must carry the
entry's name and title."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from accelcal.calib.lm_options import LMOptions
from accelcal.calib.registry import ENTRIES, TRAINERS, Entry, Registry, titles
from accelcal.calib.trainer import Trainer


def _run(*args: str) -> subprocess.CompletedProcess:
    # a wide terminal: argparse wraps help at COLUMNS, which would split names and titles
    env = {**os.environ, "COLUMNS": "1000"}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120, env=env)


def _imported(stderr: str) -> list[str]:
    """Module names from ``-X importtime`` lines: ``import time: self | cumulative | <indent>name``."""
    out = []
    for line in stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            name = line.rsplit("|", 1)[1].strip()
            if name != "imported package":   # the header line
                out.append(name)
    return out


def _option_help(stdout: str, invocation: str) -> str:
    """The help of one option (``"--mu FLOAT"``): its line and the lines below it up to the next
    option (argparse moves a help under an invocation too long to share its line)."""
    lines = stdout.splitlines()
    i = next(i for i, line in enumerate(lines) if line.lstrip().startswith(invocation))
    block = [lines[i]]
    for line in lines[i + 1:]:
        if line.lstrip().startswith("-"):
            break
        block.append(line)
    return " ".join(" ".join(block).split())


@pytest.mark.parametrize("argv", [["--help"], ["calibrate", "--help"]], ids=["help", "calibrate-help"])
def test_help_imports_no_torch(argv):
    proc = _run("-X", "importtime", "-m", "accelcal.cli", *argv)
    assert proc.returncode == 0, proc.stderr[-2000:]
    mods = _imported(proc.stderr)
    # the parse saw the package build its parser (else "no torch" would hold of nothing)
    assert {"accelcal.commands.calibrate", "accelcal.calib.registry", "accelcal.calib.lm_options"} <= set(mods)
    assert [m for m in mods if m == "torch" or m.startswith("torch.")] == []
    if argv[0] == "calibrate":
        trainer = _option_help(proc.stdout, "--trainer NAME")
        for name, title in titles():
            assert f"{name}: {title}" in trainer
        assert LMOptions().mu == 1e-3
        assert "trainlm default 0.001;" in _option_help(proc.stdout, "--mu FLOAT")


def test_names_and_titles_without_torch():
    """Names, titles, ``in``, ``len``, parse_trainers and the synthetic evaluator's check (which
    every sweep worker imports) read the entries only; looking one trainer up imports its module
    and not the others."""
    code = (
        "import json, sys\n"
        "from accelcal.calib.registry import TRAINERS, parse_trainers, titles\n"
        "import accelcal.evaluate.stress.synthetic\n"
        "out = {'names': list(TRAINERS), 'titles': titles(), 'len': len(TRAINERS), 'in': 'lm' in TRAINERS,\n"
        "       'all': parse_trainers('all'), 'torch': 'torch' in sys.modules}\n"
        "TRAINERS['linear']\n"
        "out['after'] = sorted(m for m in ('accelcal.calib.baselines', 'accelcal.calib.lm', 'accelcal.calib.fir')\n"
        "                      if m in sys.modules)\n"
        "print(json.dumps(out))\n"
    )
    proc = _run("-c", code)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout)
    loaded = [(t.name, t.title) for t in TRAINERS.values()]
    assert got["torch"] is False
    assert got["names"] == got["all"] == [n for n, _ in loaded] and got["len"] == len(loaded) and got["in"]
    assert [tuple(p) for p in got["titles"]] == loaded
    assert got["after"] == ["accelcal.calib.baselines"]


def test_every_entry_loads_to_its_trainer():
    assert [e.name for e in ENTRIES] == list(TRAINERS)
    for e in ENTRIES:
        t = e.load()
        assert isinstance(t, Trainer) and (t.name, t.title) == (e.name, e.title), e
        assert TRAINERS[e.name] is t


@pytest.mark.parametrize("target, what", [("accelcal.calib.gauss_newton:TRAINER", "'gn'"),
                                          ("accelcal.calib.lm:NO_SUCH_TRAINER", "missing")])
def test_an_entry_that_disagrees_with_its_module_raises(target, what):
    reg = Registry([Entry("lm", "Levenberg-Marquardt (LM)", target)])
    assert list(reg) == ["lm"] and "lm" in reg          # names need no import
    with pytest.raises(RuntimeError, match=what):
        reg["lm"]


@pytest.mark.parametrize("entries, match", [
    ([Entry("all", "every trainer", "accelcal.calib.lm:TRAINER")], "not 'all'"),
    ([Entry("LM", "upper case", "accelcal.calib.lm:TRAINER")], "lowercase"),
    ([Entry("lm", "a", "accelcal.calib.lm:TRAINER"), Entry("lm", "b", "accelcal.calib.lm:TRAINER")], "twice"),
    ([Entry("lm", "no attribute", "accelcal.calib.lm")], "module:attribute"),
])
def test_entries_that_cannot_be_registered(entries, match):
    with pytest.raises(ValueError, match=match):
        Registry(entries)
