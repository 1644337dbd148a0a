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


def _stored():
    return (ROOT / "benchmarks" / "RESULTS.md.in").read_text(), json.loads((ROOT / "benchmarks" / "results.json").read_text())


def _hand_edited(doc: str, results) -> list[str]:
    """The lines of ``doc`` that are not the rendering of the template with the stored values:
    ``results.py``'s own check (``hand_edits``, which ``--check`` runs on RESULTS.md)."""
    template, values = _stored()
    return results["hand_edits"](doc, template, values)


def _edit_first_figure(doc: str, results) -> tuple[str, int]:
    """``doc`` with one digit of its first figure that ends in a digit changed, and that figure's line."""
    template, values = _stored()
    for m in results["PLACEHOLDER"].finditer(template):
        prefix = results["render"](template[:m.end()], values)    # the document up to that figure's end
        if prefix[-1].isdigit():
            break
    assert doc.startswith(prefix)
    at = len(prefix) - 1
    return doc[:at] + str((int(doc[at]) + 1) % 10) + doc[at + 1:], prefix.count("\n") + 1


def test_the_document_is_its_template_filled_with_the_measured_values(results):
    template, values = _stored()
    keys = [k for k, _ in results["placeholders"](template)]
    assert len(keys) > 60
    assert set(keys) == set(values), set(keys) ^ set(values)    # nothing stored that the text does not show
    assert _hand_edited((ROOT / "RESULTS.md").read_text(), results) == []


def test_a_hand_edited_figure_is_caught(results):
    """One digit of one figure of the committed RESULTS.md changed by hand: the document's check names
    that line, and only it."""
    doc = (ROOT / "RESULTS.md").read_text()
    edited, line = _edit_first_figure(doc, results)
    got = _hand_edited(edited, results)
    assert len(got) == 1 and got[0].startswith(f"line {line}: "), got
    assert _hand_edited(doc, results) == []


def test_check_fails_on_a_hand_edited_document(results, tmp_path, monkeypatch, capsys):
    """``results.py --check`` itself (its measuring replaced by the stored values, so no figure is
    stale): the committed document passes; the same document with one digit edited fails and names
    that line (issue 35: --check compared the measured values with results.json alone)."""
    template, values = _stored()
    g = results["main"].__globals__                      # the script's own namespace, which main() reads
    monkeypatch.setitem(g, "measure", lambda log=print: {})
    monkeypatch.setitem(g, "resolve", lambda src, key: values[key])
    doc = (ROOT / "RESULTS.md").read_text()
    edited, line = _edit_first_figure(doc, results)
    out = {}
    for name, text in (("committed", doc), ("edited", edited)):
        (tmp_path / f"{name}.md").write_text(text)
        monkeypatch.setitem(g, "DOC", tmp_path / f"{name}.md")
        rc = results["main"](["--check", "--json"])
        out[name] = (rc, json.loads(capsys.readouterr().out))
    assert out["committed"][0] == 0 and out["committed"][1]["pass"] and out["committed"][1]["hand_edited"] == []
    rc, res = out["edited"]
    assert rc == 1 and not res["pass"] and res["stale"] == [], res
    assert len(res["hand_edited"]) == 1 and res["hand_edited"][0].startswith(f"line {line}: "), res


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
