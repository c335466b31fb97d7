"""The project's exception hierarchy: one root, a few specific kinds."""

from collections.abc import Callable


class MimicError(Exception):
    """Root of every error mimic raises on purpose."""


class DecodeError(MimicError):
    """A payload could not be decoded into the message model its key or encoding names."""


class RecordingError(MimicError):
    """A recording file is malformed; the message names the file, the line or frame, and the fault."""

    def __init__(self, path: object, where: str, what: str) -> None:
        self.path = str(path)
        self.where = where
        self.what = what
        super().__init__(f"{self.path}: {where}: {what}")


class ModelError(MimicError):
    """A robot model or its description is inconsistent with what the code expects."""


class SolverError(MimicError):
    """A numerical solver (QP, IK) failed; carries the problem that failed."""

    def __init__(self, message: str, problem: object = None) -> None:
        self.problem = problem
        super().__init__(message)


class RequestError(MimicError):
    """A request to a service (a query body) is invalid."""


def reason(exc: Exception, limit: int = 3, whole: str = "(value)", name: Callable[[str], str] | None = None) -> str:
    """One line saying what ``exc`` found wrong: for a pydantic ValidationError ``field: message (got
    value); ...`` for its first ``limit`` faults (its own str() is a multi-line dump with links;
    ``whole`` names a fault of the value as a whole; ``name`` renames each top-level field, e.g. as
    its flag and env variable), for anything else ``str(exc)``. The codec's DecodeError, the
    services' request refusals and their settings errors all say it this way."""
    errors = getattr(exc, "errors", None)
    if not callable(errors) or not hasattr(exc, "error_count"):
        return str(exc)
    parts = []
    found = exc.errors(include_url=False)
    # pydantic-core counts a sequence's length over its valid items only: a NaN in a 75-float array
    # also reads "should have at least 75 items ..., not 74"; that clause follows from the item's
    item_locs = [tuple(e["loc"]) for e in found]
    found = [e for e in found if not (e["type"] in ("too_short", "too_long") and any(
        len(other) > len(e["loc"]) and other[:len(e["loc"])] == tuple(e["loc"]) for other in item_locs))]
    for err in found[:limit]:
        loc = [str(p) for p in err["loc"]]
        if loc and name is not None:
            loc[0] = name(loc[0])
        where = ".".join(loc) or whole
        got = err.get("input")
        shown = "" if err["type"] == "missing" or isinstance(got, dict) else f" (got {_shown(got)})"
        parts.append(f"{where}: {err['msg']}{shown}")
    more = len(found) - len(parts)
    return "; ".join(parts) + (f" (+{more} more)" if more > 0 else "")


def _shown(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
