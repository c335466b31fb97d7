"""The message base: a frozen pydantic model with a header, and the field types messages share."""

from __future__ import annotations

import itertools
import time
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

#: A finite float. The check runs inside pydantic-core (no Python call per value or per array); the
#: models' ``allow_inf_nan=False`` says the same for their plain float fields, this makes the array
#: types below self-contained. A NaN is reported as ``<field>.<index>: Input should be a finite number``.
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
#: A sequence of finite floats; the codec packs it as raw little-endian float64.
FloatArray = tuple[FiniteFloat, ...]
#: A 3-vector [x, y, z].
Vec3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]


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
    def build(cls, *, seq: int = 0, source: str = "", origin_stamp_s: float | None = None, **fields: Any):
        """Make a message with a fresh header, validated once.

        The header goes in as a map inside the one validation of the whole message (pydantic-core
        validates it as the nested model): building a ``Header`` first and then the message ran two
        validations, and the Python-level ``__init__`` of each, for the same result.

        Raises:
            pydantic.ValidationError: a field (or ``origin_stamp_s``) is invalid.
        """
        if "header" in fields:
            raise TypeError(f"{cls.__name__}.build makes the header itself; pass seq, source and origin_stamp_s instead")
        stamp = now_s()
        fields["header"] = {
            "schema_name": cls.SCHEMA,
            "version": cls.VERSION,
            "seq": seq,
            "stamp_s": stamp,
            "origin_stamp_s": stamp if origin_stamp_s is None else origin_stamp_s,
            "source": source,
        }
        return cls.__pydantic_validator__.validate_python(fields)


def as_matrix(values: tuple[float, ...], columns: int) -> np.ndarray:
    """A flat float array viewed as rows of ``columns``."""
    return np.asarray(values, dtype=np.float64).reshape(-1, columns)


class SequenceCounter:
    """Thread-safe monotonically increasing sequence numbers for one publisher."""

    def __init__(self) -> None:
        self._counter = itertools.count()

    def next(self) -> int:
        return next(self._counter)
