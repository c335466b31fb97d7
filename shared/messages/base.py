"""The message base: a frozen pydantic model with a header, and the field types messages share."""

from __future__ import annotations

import itertools
import math
import time
from typing import Annotated, ClassVar

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field


def _finite_all(values: tuple[float, ...]) -> tuple[float, ...]:
    if all(map(math.isfinite, values)):  # the common case, without a Python frame per element
        return values
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise ValueError(f"element {i} is {v}; only finite numbers are accepted")
    return values


#: A sequence of finite floats; the codec packs it as raw little-endian float64.
FloatArray = Annotated[tuple[float, ...], AfterValidator(_finite_all)]
#: A 3-vector [x, y, z].
Vec3 = Annotated[tuple[float, float, float], AfterValidator(_finite_all)]


def now_s() -> float:
    """Wall-clock stamp used in headers [s since the Unix epoch]."""
    return time.time()


class Frozen(BaseModel):
    """Frozen, strict model: unknown fields and NaN/inf are rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Header(Frozen):
    """What every message carries: which schema, which message, when, and from which capture frame."""

    schema_name: str = Field(description="message schema, e.g. 'mimic.SkeletonFrame'")
    version: int = Field(ge=1, description="schema version")
    seq: int = Field(ge=0, description="sequence number per publisher, +1 per message")
    stamp_s: float = Field(description="when this message was made [s, Unix time]")
    origin_stamp_s: float = Field(description="stamp of the capture frame it descends from [s, Unix time]")
    source: str = Field(description="the service (name/instance) that published it")


class Message(Frozen):
    """Base of every bus message. Subclasses set SCHEMA and VERSION."""

    SCHEMA: ClassVar[str]
    VERSION: ClassVar[int]

    header: Header

    @classmethod
    def schema_id(cls) -> str:
        """``name/version``, as used in the sample encoding (``application/msgpack;mimic.X/1``)."""
        return f"{cls.SCHEMA}/{cls.VERSION}"

    @classmethod
    def make_header(cls, *, seq: int = 0, source: str = "", origin_stamp_s: float | None = None) -> Header:
        stamp = now_s()
        return Header(
            schema_name=cls.SCHEMA,
            version=cls.VERSION,
            seq=seq,
            stamp_s=stamp,
            origin_stamp_s=stamp if origin_stamp_s is None else origin_stamp_s,
            source=source,
        )

    @classmethod
    def build(cls, *, seq: int = 0, source: str = "", origin_stamp_s: float | None = None, **fields):
        """Make a message with a fresh header."""
        return cls(header=cls.make_header(seq=seq, source=source, origin_stamp_s=origin_stamp_s), **fields)


def as_matrix(values: tuple[float, ...], columns: int) -> np.ndarray:
    """A flat float array viewed as rows of ``columns``."""
    return np.asarray(values, dtype=np.float64).reshape(-1, columns)


class SequenceCounter:
    """Thread-safe monotonically increasing sequence numbers for one publisher."""

    def __init__(self) -> None:
        self._counter = itertools.count()

    def next(self) -> int:
        return next(self._counter)
