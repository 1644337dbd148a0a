"""Content-addressed cache of expensive intermediate results (reference paths, ...).

An entry is addressed by the sha256 of the canonical JSON of its key (which the
caller fills with everything the result depends on: scenario file bytes, seed,
duration, ...) plus the accelcal software version and this cache's format
version. It is two files in ``ROOT/KIND/ab/``::

    <hash>.npz    the arrays (numpy .npz, read with allow_pickle=False)
    <hash>.json   {"format", "kind", "key", "software_version", "npz_sha256", "meta"}

Both are written atomically (temp file + rename), the .npz first, so the .json,
which carries the .npz checksum, commits the entry. On read, an entry whose
.json does not parse, whose key/version/format differ from the request (stale),
whose .npz is missing or whose checksum does not match (corrupt) is reported on
stderr and rebuilt; it is never trusted.

The folder is ``$ACCELCAL_CACHE`` if set, else ``~/.cache/accelcal``. Deleting it
is always safe.
"""
from __future__ import annotations

import hashlib
import importlib.util
import io
import json
import os
from pathlib import Path
from typing import Callable

import numpy as np

from accelcal.core.version import __version__
from accelcal.core.atomic import write_bytes, write_json
from accelcal.core.progress import log

CACHE_FORMAT = 1


def code_fingerprint(*modules: str) -> str:
    """sha256 of the source of the named modules (dotted names, e.g. ``"accelcal.sim.vehicle.truth"``).

    Part of every cache key, so an edit of the code that builds an entry (between
    releases, at the same software version) never serves entries built by the old code.
    A name that resolves to no source file raises: after a rename, a silently skipped
    module would let the cache serve entries its edited code no longer builds.
    """
    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = Path(spec.origin) if spec is not None and spec.origin else None
        if origin is None or origin.suffix != ".py" or not origin.is_file():
            raise RuntimeError(f"code_fingerprint: module {name!r} has no source file; update the "
                               "cache key's module list after a rename")
        h.update(name.encode() + b"\0" + origin.read_bytes())
    return h.hexdigest()


def default_root() -> Path:
    env = os.environ.get("ACCELCAL_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "accelcal"


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


class Cache:
    """A content-addressed store; see the module docstring."""

    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root) if root is not None else default_root()
        self.hits = 0
        self.misses = 0
        self.rebuilt = 0

    def _full_key(self, kind: str, key: dict) -> dict:
        return {"kind": kind, "key": key, "software_version": __version__, "format": CACHE_FORMAT}

    def address(self, kind: str, key: dict) -> str:
        """sha256 hex digest that names the entry for ``kind`` / ``key``."""
        return hashlib.sha256(_canonical(self._full_key(kind, key)).encode()).hexdigest()

    def paths(self, kind: str, key: dict) -> tuple[Path, Path]:
        h = self.address(kind, key)
        d = self.root / kind / h[:2]
        return d / f"{h}.npz", d / f"{h}.json"

    def has(self, kind: str, key: dict) -> bool:
        """Whether an entry for ``key`` is stored (its index file exists; not verified: for scheduling)."""
        return self.paths(kind, key)[1].exists()

    def get(self, kind: str, key: dict) -> tuple[dict[str, np.ndarray], dict] | None:
        """The stored (arrays, meta), or None when absent, stale or corrupt (reported)."""
        npz_path, json_path = self.paths(kind, key)
        if not json_path.exists():
            return None
        why = None
        try:
            head = json.loads(json_path.read_text("utf-8"))
            if not isinstance(head, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            why = f"unreadable index ({exc})"
        else:
            full = self._full_key(kind, key)
            if head.get("format") != CACHE_FORMAT:
                why = f"stale (format {head.get('format')!r}, expected {CACHE_FORMAT})"
            elif head.get("software_version") != __version__:
                why = f"stale (software version {head.get('software_version')!r}, expected {__version__!r})"
            elif _canonical(head.get("key")) != _canonical(full["key"]) or head.get("kind") != kind:
                why = "stale (stored key differs from the request)"
            elif not npz_path.exists():
                why = "data file missing"
            else:
                blob = npz_path.read_bytes()
                if hashlib.sha256(blob).hexdigest() != head.get("npz_sha256"):
                    why = "corrupt (checksum mismatch)"
                else:
                    try:
                        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
                            arrays = {k: z[k] for k in z.files}
                        meta = head.get("meta", {})
                        if not isinstance(meta, dict):
                            raise ValueError("meta is not an object")
                    except Exception as exc:  # a damaged zip raises several types
                        why = f"corrupt ({type(exc).__name__}: {exc})"
                    else:
                        return arrays, meta
        log(f"accelcal cache: entry {json_path} is {why}; rebuilding")
        self.rebuilt += 1
        return None

    def put(self, kind: str, key: dict, arrays: dict[str, np.ndarray], meta: dict) -> None:
        npz_path, json_path = self.paths(kind, key)
        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        blob = buf.getvalue()
        write_bytes(npz_path, blob)
        head = {**self._full_key(kind, key), "npz_sha256": hashlib.sha256(blob).hexdigest(), "meta": meta}
        write_json(json_path, head)

    def get_or_build(self, kind: str, key: dict,
                     build: Callable[[], tuple[dict[str, np.ndarray], dict]]) -> tuple[dict[str, np.ndarray], dict]:
        """Return the cached (arrays, meta) for ``key``, building and storing it on a miss."""
        hit = self.get(kind, key)
        if hit is not None:
            self.hits += 1
            return hit
        self.misses += 1
        arrays, meta = build()
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        if any(a.dtype == object for a in arrays.values()):
            raise TypeError("cache arrays must be numeric (no object arrays: they would need pickle)")
        meta = json.loads(_canonical(meta))  # what a later hit returns, exactly
        try:
            self.put(kind, key, arrays, meta)
        except OSError as exc:  # a read-only or full disk must not fail the run
            log(f"accelcal cache: could not store an entry under {self.root} ({exc}); continuing uncached")
        return arrays, meta
