"""Stress-testing calibration: scenarios x sensor models x seeds x trainers x protocols.

The Python API behind ``accelcal stress`` (a notebook calls it the same way)::

    from accelcal.evaluate import stress
    spec = stress.load_spec_file("sweeps/example.toml")          # or stress.spec_from_mapping({...})
    outcome = stress.run_sweep(spec, "out/sweep", workers=2)     # backend="local" | "ray" | "inline"
    stress.write_report("out/sweep")                             # summary.md + PNGs
    stress.summary("out/sweep")                                  # the --json object

Modules: :mod:`.spec` (spec files; re-exports :mod:`.spec_types`, the spec dataclass and its hash, and
:mod:`.spec_parse`, parsing and validation), :mod:`.grid` (cells and their stable ids), :mod:`.store`
(``sweep.json`` + ``results.jsonl``), :mod:`.run` (backends, the sweep loop; its local backend is the
campaigns' pool, :mod:`accelcal.evaluate.pool`), :mod:`.report` (table, plots, summary.md),
:mod:`.calib_eval` (the real evaluator: drive pipeline + calibrator),
:mod:`.synthetic` (a closed-form stand-in to test the machinery) and :mod:`.worst` (the
finished cells and the worst one's drive and model, for ``accelcal view DIR``; not imported
here, since it loads the simulator and torch, which the synthetic evaluator's workers need not).
"""
from accelcal.evaluate.stress.grid import Cell, SensorVariant, expand
from accelcal.evaluate.stress.report import summary, write_report
from accelcal.evaluate.stress.run import BACKENDS, SweepOutcome, run_sweep, validate
from accelcal.evaluate.stress.spec import SensorBase, SweepSpec, Vary, load_spec_file, spec_from_mapping
from accelcal.evaluate.stress.store import ResultStore, comparable, read_records, spec_of_folder

__all__ = ["Cell", "SensorVariant", "expand", "summary", "write_report", "BACKENDS", "SweepOutcome",
           "run_sweep", "validate", "SensorBase", "SweepSpec", "Vary", "load_spec_file", "spec_from_mapping",
           "ResultStore", "comparable", "read_records", "spec_of_folder", "sweep"]


def sweep(spec: SweepSpec, out, **kw) -> dict:
    """Run (or resume) a sweep, write its report and return the summary with the report's paths."""
    run_sweep(spec, out, **kw)
    paths = write_report(out)
    return {**summary(out), "report": paths["summary"], "plots": paths["plots"]}
