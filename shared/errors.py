"""The project's exception hierarchy: one root, a few specific kinds."""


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
