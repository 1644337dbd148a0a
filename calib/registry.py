"""Every trainer, in one place: ``calibrate``, ``--trainer`` (its help, ``all``), the paper's
table and the stress evaluators all read :data:`TRAINERS`.

A new trainer is a module defining an :class:`accelcal.calib.trainer.Trainer` and ONE entry in
:data:`ENTRIES` (its name, its title and ``"module:attribute"``); the order of the entries is
its place in ``--trainer all`` and in the tables.

The entries name a trainer without importing it, as gymnasium registers an environment by its
id and ``entry_point="module:Class"`` (``gymnasium.envs.registration.register``) and imports the
module on ``gymnasium.make``: every trainer module imports torch (1.7 s CPU), and cli.py builds
every command's parser, so ``accelcal --help``, ``accelcal calibrate --help`` and the sweep
workers' name checks read names and titles from the entries, and a trainer's module is imported
the first time the trainer is looked up. The loaded trainer must carry its entry's name and
title (:meth:`Entry.load`), so the help cannot drift from the trainers it lists.
"""
from __future__ import annotations

import importlib
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from accelcal.core.errors import BadInput, did_you_mean

if TYPE_CHECKING:  # for annotations only: trainer.py imports torch
    from accelcal.calib.trainer import Trainer

#: what ``--trainer`` can take as one name of a comma list
_NAME = re.compile(r"[a-z][a-z0-9_-]*")


@dataclass(frozen=True)
class Entry:
    """One trainer as the registry knows it before importing its module."""

    name: str     # ``--trainer NAME``; the loaded Trainer's ``name``
    title: str    # for people (``--trainer`` help, the paper's table); the loaded Trainer's ``title``
    target: str   # where the Trainer is: ``"module:attribute"``

    def load(self) -> Trainer:
        """Import the module and return its Trainer. An object that is missing or does not carry
        the entry's name and title is a programming error (the entry and the module disagree):
        RuntimeError naming both."""
        module, _, attr = self.target.partition(":")
        found = getattr(importlib.import_module(module), attr, None)
        got = (getattr(found, "name", None), getattr(found, "title", None))
        if got != (self.name, self.title):
            what = "missing" if found is None else f"{type(found).__name__} {got[0]!r} ({got[1]!r})"
            raise RuntimeError(f"trainer entry {self.name!r} ({self.title!r}): {self.target} is {what}")
        return found


class Registry(Mapping):
    """Name -> Trainer, read-only, in the order of its entries. Iterating, ``len``, ``in`` and
    :meth:`titles` read the entries alone; ``registry[name]`` (so ``values()``, ``items()``,
    ``get()``) imports that trainer's module on first use and keeps the Trainer."""

    def __init__(self, entries: Iterable[Entry]):
        self._entries = _by_name(entries)
        self._loaded: dict[str, Trainer] = {}

    def __getitem__(self, name: str) -> Trainer:
        if name not in self._loaded:
            self._loaded[name] = self._entries[name].load()
        return self._loaded[name]

    def __contains__(self, name) -> bool:  # Mapping's would look the trainer up, i.e. import it
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def titles(self) -> tuple[tuple[str, str], ...]:
        """(name, title) of every trainer, in order, without importing any."""
        return tuple((e.name, e.title) for e in self._entries.values())

    def __repr__(self) -> str:
        return f"Registry({', '.join(self._entries)})"


def _by_name(entries: Iterable[Entry]) -> dict[str, Entry]:
    """The entries by name, in order. ValueError for a name ``--trainer`` cannot take (not
    :data:`_NAME`, or ``all``), a name given twice, or a target that is not ``module:attribute``."""
    out: dict[str, Entry] = {}
    for e in entries:
        if not _NAME.fullmatch(e.name) or e.name == "all":
            raise ValueError(f"trainer name {e.name!r} must be lowercase letters, digits, '_' or '-' "
                             "(and not 'all')")
        if e.name in out:
            raise ValueError(f"trainer {e.name!r} is registered twice")
        module, sep, attr = e.target.partition(":")
        if not (module and sep and attr.isidentifier()):
            raise ValueError(f"trainer {e.name!r}: target {e.target!r} is not 'module:attribute'")
        out[e.name] = e
    return out


# -- the registry: one entry per trainer ---------------------------------------------------------
ENTRIES = (
    Entry("lm", "Levenberg-Marquardt (LM)", "accelcal.calib.lm:TRAINER"),
    Entry("gn", "Newton (Gauss-Newton)", "accelcal.calib.gauss_newton:TRAINER"),
    Entry("gd", "Gradient Descent (GD)", "accelcal.calib.first_order:GD_TRAINER"),
    Entry("adam", "Adam", "accelcal.calib.first_order:ADAM_TRAINER"),
    Entry("linear", "linear (bias+scale+misalignment)", "accelcal.calib.baselines:LINEAR_TRAINER"),
    Entry("fir", "linear FIR on the network's inputs (least squares)", "accelcal.calib.fir:TRAINER"),
    Entry("none", "no calibration", "accelcal.calib.baselines:NONE_TRAINER"),
)
# ------------------------------------------------------------------------------------------------

#: name -> Trainer, in the order of :data:`ENTRIES`
TRAINERS = Registry(ENTRIES)


def titles() -> tuple[tuple[str, str], ...]:
    """(name, title) of every trainer, in the order of ``--trainer all``, without importing torch."""
    return TRAINERS.titles()


def parse_trainers(trainers) -> tuple[str, ...]:
    """``"lm"``, ``"lm,linear"``, ``"all"`` or a sequence of those -> distinct names, in the order given."""
    items = [trainers] if isinstance(trainers, str) else list(trainers)
    out: list[str] = []
    for item in items:
        for t in str(item).split(","):
            t = t.strip()
            if t == "all":
                out += [x for x in TRAINERS if x not in out]
            elif t in TRAINERS:
                if t not in out:
                    out.append(t)
            else:
                raise BadInput(f"trainer {t!r}{did_you_mean(t, [*TRAINERS, 'all'])} is not one of "
                               f"{', '.join(TRAINERS)} or 'all'", field="--trainer")
    if not out:
        raise BadInput("no trainer given", field="--trainer")
    return tuple(out)
