"""RESULTS.md holds measured figures only: it is the rendering of its template with the values that
``benchmarks/results.py --write`` measured (``--check`` remeasures them; ``make bench`` runs it)."""
from __future__ import annotations

import json
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def results():
    return runpy.run_path(str(ROOT / "benchmarks" / "results.py"))


def test_the_document_is_its_template_filled_with_the_measured_values(results):
    template = (ROOT / "benchmarks" / "RESULTS.md.in").read_text()
    values = json.loads((ROOT / "benchmarks" / "results.json").read_text())
    keys = [k for k, _ in results["placeholders"](template)]
    assert len(keys) > 60
    assert set(keys) == set(values), set(keys) ^ set(values)    # nothing stored that the text does not show
    assert (ROOT / "RESULTS.md").read_text() == results["render"](template, values)


def test_a_hand_edited_figure_is_caught(results):
    template = "LM {{paper/x|.4f}} and {{demo/results[trainer=lm,axis=x]/rmse|.3f}}\n"
    values = {"paper/x": 0.03114, "demo/results[trainer=lm,axis=x]/rmse": 0.0115}
    doc = results["render"](template, values)
    assert doc.endswith("LM 0.0311 and 0.011\n")
    assert doc.replace("0.0311", "0.0300") != results["render"](template, values)


def test_paths_pick_list_elements_by_their_keys(results):
    data = {"demo": {"results": [{"trainer": "lm", "axis": "x", "rmse": 1.0}, {"trainer": "lm", "axis": "y", "rmse": 2.0},
                                 {"trainer": "fir", "axis": "x", "rmse": 3.0}]},
            "paper": {"gn_rtol_sweep": {"1e-08": {"rmse": {"mean": 4.0}}}, "rows": [[5.0]]}}
    resolve = results["resolve"]
    assert resolve(data, "demo/results[trainer=lm,axis=y]/rmse") == 2.0
    assert resolve(data, "paper/gn_rtol_sweep/1e-08/rmse/mean") == 4.0     # a key with a dot in it
    assert resolve(data, "paper/rows/0/0") == 5.0
    with pytest.raises(KeyError):
        resolve(data, "demo/results[trainer=lm]/rmse")                     # two rows match: ambiguous
