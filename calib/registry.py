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

Plugins (README "Plugins"; the contract is :mod:`accelcal.calib.plugin`) come after the built-ins, in
``--trainer all`` too: the entry points of the group :data:`GROUP` of the installed distributions
(``[project.entry-points."accelcal.trainers"] NAME = "module:attr"``, sorted by name: the entry point's
name IS the trainer's name, so listing them and checking a name imports nothing), then the targets of
:data:`ENV` (``ACCELCAL_TRAINERS=pkg.mod:attr,...``), then those given as ``--trainer pkg.mod:attr``
(:meth:`Registry.add`, which also puts them in :data:`ENV` so that worker processes find them). A
plugin's title is its object's: read by importing the plugin's module alone (never torch: the plugin
contract is numpy only) when the help is printed or the trainer is used. A plugin that does not load
is an error of that plugin only, when it is asked for (one line naming it); ``--help`` lists it with
why. The same list is what a plugin model file may name (:class:`accelcal.calib.kinds.Plugin`): a
model file never makes accelcal import a module that is not one of these.
"""
from __future__ import annotations

import importlib
import os
import re
from importlib.metadata import entry_points
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from accelcal.core.errors import BadInput, did_you_mean

from accelcal.calib.plugin import PluginError, as_trainer

# "Trainer" in the annotations is accelcal.calib.trainer.Trainer (or a plugin's
# accelcal.calib.plugin.PluginTrainer), not imported: trainer.py imports torch, and the model's
# kinds import this module (a plugin model finds its plugin here)

#: what ``--trainer`` can take as one name of a comma list
_NAME = re.compile(r"[a-z][a-z0-9_-]*")


@dataclass(frozen=True)
class Entry:
    """One trainer as the registry knows it before importing its module."""

    name: str     # ``--trainer NAME``; the loaded Trainer's ``name``
    title: str | None   # for people (``--trainer`` help, the paper's table); None: a plugin's, read on load
    target: str   # where the Trainer is: ``"module:attribute"``
    origin: str | None = None   # a plugin's: where it was found (``entry point of DIST VERSION``, ...)

    @property
    def is_plugin(self) -> bool:
        return self.origin is not None

    def load(self) -> "Trainer":
        """Import the module and return its Trainer. An object that is missing or does not carry
        the entry's name and title is a programming error (the entry and the module disagree):
        RuntimeError naming both. A plugin's failures are BadInput naming the plugin
        (:func:`accelcal.calib.plugin.as_trainer` wraps a plugin object in a
        :class:`accelcal.calib.plugin.PluginTrainer`)."""
        if self.is_plugin:
            return as_trainer(self.load_object(), self)
        module, _, attr = self.target.partition(":")
        found = getattr(importlib.import_module(module), attr, None)
        got = (getattr(found, "name", None), getattr(found, "title", None))
        if got != (self.name, self.title):
            what = "missing" if found is None else f"{type(found).__name__} {got[0]!r} ({got[1]!r})"
            raise RuntimeError(f"trainer entry {self.name!r} ({self.title!r}): {self.target} is {what}")
        return found

    def load_object(self):
        """A plugin's object as its module defines it (only its module is imported). BadInput naming the
        plugin when the module does not import, the attribute is missing or its ``name`` is not the entry's."""
        module, _, attr = self.target.partition(":")
        try:
            found = getattr(importlib.import_module(module), attr, _MISSING)
        except Exception as exc:   # the plugin's own code: whatever it raises is its failure
            raise PluginError(self, f"module {module!r} does not import ({type(exc).__name__}: "
                                    f"{_first_line(exc)})") from None
        if found is _MISSING:
            raise PluginError(self, f"module {module!r} has no attribute {attr!r}")
        name = getattr(found, "name", None)
        if name != self.name:
            raise PluginError(self, f"its object's name is {name!r}, not the entry point's {self.name!r}")
        return found

    def describe(self) -> str:
        """``NAME (module:attr, ORIGIN)``: how a plugin is named in every message about it."""
        if self.name == "?":    # not loaded far enough to know its name
            return f"plugin trainer {self.target} ({self.origin})"
        return f"plugin trainer {self.name!r} ({self.target}, {self.origin})"


_MISSING = object()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else "(no message)"


class Registry(Mapping):
    """Name -> Trainer, read-only, in the order of its entries. Iterating, ``len``, ``in`` and
    :meth:`titles` read the entries alone (a plugin's title imports its module, never torch);
    ``registry[name]`` (so ``values()``, ``items()``, ``get()``) imports that trainer's module on first
    use and keeps the Trainer. ``plugins``: a callable giving the plugin entries, called on first use."""

    def __init__(self, entries: Iterable[Entry], plugins=None):
        self._builtin = _by_name(entries)
        self._plugins = plugins
        self._all: dict[str, Entry] | None = None if plugins else dict(self._builtin)
        self._loaded: dict = {}
        #: plugin entries left out, with why (a name taken or malformed), for ``--help``
        self.ignored: list[tuple[Entry, str]] = []

    @property
    def _entries(self) -> dict[str, Entry]:
        if self._all is None:
            self._all = dict(self._builtin)
            for e in self._plugins():
                self._take(e)
        return self._all

    def _take(self, e: Entry) -> bool:
        why = _bad_plugin(e, self._all)
        if why:
            self.ignored.append((e, why))
            return False
        self._all[e.name] = e
        return True

    def __getitem__(self, name: str) -> "Trainer":
        if name not in self._loaded:
            self._loaded[name] = self._entries[name].load()
        return self._loaded[name]

    def __contains__(self, name) -> bool:  # Mapping's would look the trainer up, i.e. import it
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def entry(self, name: str) -> Entry:
        return self._entries[name]

    def plugin_entries(self) -> list[Entry]:
        return [e for e in self._entries.values() if e.is_plugin]

    def by_target(self, target: str) -> Entry | None:
        """The plugin entry of ``target`` (``module:attr``), or None: the only modules a model file may
        make accelcal import (:class:`accelcal.calib.kinds.Plugin`)."""
        return next((e for e in self.plugin_entries() if e.target == target), None)

    def add(self, target: str) -> str:
        """``--trainer pkg.mod:attr``: the plugin at ``target`` (its module imported to read its name),
        added after the others; its name. It is added to :data:`ENV` too, so that the worker processes of
        ``stress`` and ``paper`` (a fork server's children) find it. BadInput naming it when it does not load."""
        known = self.by_target(target)
        if known is not None:
            return known.name
        module, sep, attr = target.partition(":")
        if not (sep and attr.isidentifier() and all(p.isidentifier() for p in module.split("."))):
            raise BadInput(f"{target!r} is not 'package.module:attribute'", field="--trainer")
        e = _adhoc(target, "--trainer")
        if not self._take(e):
            raise BadInput(f"{e.describe()}: {self.ignored[-1][1]}", field="--trainer")
        os.environ[ENV] = ",".join(t for t in (*_env_targets(), target) if t)
        return e.name

    def titles(self) -> tuple[tuple[str, str], ...]:
        """(name, title) of every trainer, in order, without importing any built-in (a plugin's title
        is its object's: its module alone is imported; one that does not load says why)."""
        out = []
        for e in self._entries.values():
            if e.title is not None:
                out.append((e.name, e.title))
                continue
            try:
                title = getattr(e.load_object(), "title", None)
                out.append((e.name, f"{title} [plugin {e.target}]" if isinstance(title, str) else
                            f"(no title) [plugin {e.target}]"))
            except BadInput as exc:
                out.append((e.name, f"(does not load: {exc})"))
        return tuple(out) + tuple((e.name, f"(ignored plugin {e.target}: {why})") for e, why in self.ignored)

    def __repr__(self) -> str:
        return f"Registry({', '.join(self._entries)})"


#: the entry-point group of plugin trainers (module docstring)
GROUP = "accelcal.trainers"
#: the environment variable of plugin targets (``pkg.mod:attr,...``; module docstring)
ENV = "ACCELCAL_TRAINERS"


def _env_targets() -> list[str]:
    return [t.strip() for t in os.environ.get(ENV, "").split(",") if t.strip()]


def _adhoc(target: str, origin: str) -> Entry:
    """A plugin named by its target alone: its module is imported to read the object's name."""
    probe = Entry("?", None, target, origin)
    module, _, attr = target.partition(":")
    try:
        found = getattr(importlib.import_module(module), attr, _MISSING)
    except Exception as exc:
        raise PluginError(probe, f"module {module!r} does not import ({type(exc).__name__}: "
                                 f"{_first_line(exc)})") from None
    if found is _MISSING:
        raise PluginError(probe, f"module {module!r} has no attribute {attr!r}")
    name = getattr(found, "name", None)
    if not isinstance(name, str):
        raise PluginError(probe, f"its object has no name (a str attribute 'name'), it is {type(found).__name__}")
    return Entry(name, None, target, origin)


def _discover() -> list[Entry]:
    """The plugin entries: the installed entry points of :data:`GROUP` (by name), then :data:`ENV`'s."""
    out = []
    for ep in sorted(entry_points(group=GROUP), key=lambda ep: ep.name):
        dist = getattr(ep, "dist", None)
        where = f"entry point of {dist.name} {dist.version}" if dist is not None else "entry point"
        out.append(Entry(ep.name, None, ep.value.split("[")[0].strip(), where))
    for target in _env_targets():
        if any(e.target == target for e in out):
            continue
        try:
            out.append(_adhoc(target, ENV))
        except BadInput:
            # named in the environment but broken: said when it is asked for by its target
            continue
    return out


def _bad_plugin(e: Entry, taken: Mapping[str, Entry]) -> str | None:
    """Why a plugin entry is left out (None: it is taken)."""
    if not _NAME.fullmatch(e.name) or e.name == "all":
        return "its name must be lowercase letters, digits, '_' or '-' (and not 'all')"
    if e.name in taken:
        other = taken[e.name]
        return f"the name {e.name!r} is taken by {'the built-in' if not other.is_plugin else other.describe()}"
    module, sep, attr = e.target.partition(":")
    if not (module and sep and attr.isidentifier()):
        return f"target {e.target!r} is not 'module:attribute'"
    return None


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

#: name -> Trainer, in the order of :data:`ENTRIES`, then the plugins (module docstring)
TRAINERS = Registry(ENTRIES, plugins=_discover)


def titles() -> tuple[tuple[str, str], ...]:
    """(name, title) of every trainer, in the order of ``--trainer all``, without importing torch."""
    return TRAINERS.titles()


def parse_trainers(trainers) -> tuple[str, ...]:
    """``"lm"``, ``"lm,linear"``, ``"all"``, ``"pkg.mod:attr"`` (a plugin by its target, :meth:`Registry.add`)
    or a sequence of those -> distinct names, in the order given."""
    items = [trainers] if isinstance(trainers, str) else list(trainers)
    out: list[str] = []
    for item in items:
        for t in str(item).split(","):
            t = t.strip()
            if ":" in t:
                t = TRAINERS.add(t)
            if t == "all":
                out += [x for x in TRAINERS if x not in out]
            elif t in TRAINERS:
                if t not in out:
                    out.append(t)
            else:
                raise BadInput(f"trainer {t!r}{did_you_mean(t, [*TRAINERS, 'all'])} is not one of "
                               f"{', '.join(TRAINERS)}, 'all' or a plugin's 'package.module:attribute'",
                               field="--trainer")
    if not out:
        raise BadInput("no trainer given", field="--trainer")
    return tuple(out)
