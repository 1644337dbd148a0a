"""The seeds a repeated run takes: ``--repeat N`` or ``--seeds 0,3,7``, checked before any work (and
before the calibrator's imports: this module needs neither torch nor numpy)."""
from __future__ import annotations

from typing import Sequence

from accelcal.core.errors import BadInput


def check_seeds(seeds: Sequence[int]) -> list[int]:
    """Distinct non-negative integer seeds, at least one (BadInput naming ``--seeds`` otherwise)."""
    try:
        out = [int(s) for s in seeds]
    except (TypeError, ValueError):
        raise BadInput(f"seeds {seeds!r} are not integers", field="--seeds") from None
    if not out:
        raise BadInput("no seed given", field="--seeds")
    negative = [s for s in out if s < 0]
    if negative:
        raise BadInput(f"seed {negative[0]} is negative; seeds are integers >= 0", field="--seeds")
    twice = next((s for k, s in enumerate(out) if s in out[:k]), None)
    if twice is not None:
        raise BadInput(f"seed {twice} is given twice in {','.join(map(str, out))}; each seed is one repeat, "
                       "name it once", field="--seeds")
    return out


def seeds_for(repeat: int | None, seeds: str | None, base: int = 0) -> list[int]:
    """The seeds of ``--repeat N`` (``base .. base + N - 1``) or ``--seeds 0,3,7``; one of them or neither
    (``[base]``). BadInput naming the flag for ``--repeat`` < 1, both given, or a bad list."""
    if repeat is not None and seeds is not None:
        raise BadInput("give --repeat or --seeds, not both", field="--seeds")
    if seeds is not None:
        try:
            parsed = [int(s) for s in str(seeds).split(",") if s.strip()]
        except ValueError:
            raise BadInput(f"seeds {seeds!r} are not a comma list of integers", field="--seeds") from None
        # outside the try: check_seeds' own BadInput (a ValueError) says what is wrong with the list
        return check_seeds(parsed)
    if repeat is None:
        return [int(base)]
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise BadInput(f"repeat {repeat!r} must be an integer >= 1", field="--repeat")
    return list(range(int(base), int(base) + repeat))
