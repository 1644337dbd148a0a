"""Error types that map onto the CLI's exit codes (README: 0 ok, 2 bad input, 1 internal error)."""
import difflib
import os


class BadInput(ValueError):
    """Input the user can fix: a bad file, field or value. The CLI exits with code 2.

    The message is one line and names the offending file, field and value, e.g.
    ``drive.parquet: column 't': time is not strictly increasing at row 17 (1.2 -> 1.1)``.
    """

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        parts = []
        if source:
            parts.append(str(source))
        if field:
            parts.append(f"{field!r}" if not field.startswith(("column", "key", "--")) else field)
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)


def did_you_mean(name: str, known, given: str | None = None) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``known`` to a mistyped ``name``, else ``""``; never
    what the user typed (``given``, default ``name``; a caller that normalizes ``name`` first, e.g. to upper
    case, passes the original): a name that is known but not accepted where it was given needs another
    message."""
    typed = str(name if given is None else given)
    hint = difflib.get_close_matches(str(name), [str(k) for k in known if str(k) != typed], n=1, cutoff=0.6)
    return f" (did you mean {hint[0]!r}?)" if hint else ""


def require_file(path, expected: str) -> str:
    """``str(path)`` if it is an existing file; otherwise the BadInput a user sees for it."""
    where = str(path)
    if not os.path.exists(where):
        raise BadInput("file does not exist", source=where)
    if os.path.isdir(where):
        raise BadInput(f"is a folder, expected {expected}", source=where)
    return where
