"""msgpack codec for bus messages: maps, never arrays; float arrays packed as raw float64; typed errors.

A payload is the message's fields as a msgpack map. Any sequence of four or more floats is packed
as msgpack extension type 1 holding little-endian IEEE-754 float64 values (9 bytes per float
become 8, and packing is one memcpy instead of one call per float). Decoding checks the header's
schema name and version against the model the caller expects and validates every field; any
fault raises :class:`shared.errors.DecodeError` saying what was wrong.
"""

from __future__ import annotations

import json
import struct
from typing import Any, TypeVar

import msgpack
from pydantic import ValidationError

from shared.errors import DecodeError
from shared.messages import MESSAGES, Message

FLOAT64_EXT = 1
_MIN_PACKED = 4
_FLOAT_ONLY = {float}
_CONTAINERS = (dict, tuple, list)
ENCODING_PREFIX = "application/msgpack"

M = TypeVar("M", bound=Message)


def encoding_of(model: type[Message]) -> str:
    """The sample encoding string, ``application/msgpack;mimic.X/1``."""
    return f"{ENCODING_PREFIX};{model.schema_id()}"


def _pack_floats(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _pack_floats(v) if isinstance(v, _CONTAINERS) else v for k, v in obj.items()}
    if isinstance(obj, (tuple, list)):
        types = set(map(type, obj))  # one C-level pass instead of a Python check per element
        if types == _FLOAT_ONLY and len(obj) >= _MIN_PACKED:
            return msgpack.ExtType(FLOAT64_EXT, struct.pack(f"<{len(obj)}d", *obj))
        if types.isdisjoint(_CONTAINERS):
            return obj  # scalars only (e.g. 25 tracking states): msgpack packs the tuple as an array
        return [_pack_floats(v) if isinstance(v, _CONTAINERS) else v for v in obj]
    return obj


def _ext_hook(code: int, data: bytes) -> Any:
    if code != FLOAT64_EXT:
        raise DecodeError(f"unknown msgpack extension type {code}; mimic uses only type {FLOAT64_EXT} (float64 array)")
    if len(data) % 8:
        raise DecodeError(f"float64 array extension holds {len(data)} bytes, not a multiple of 8")
    return struct.unpack(f"<{len(data) // 8}d", data)


def encode(message: Message) -> bytes:
    """Serialise a message to a msgpack map."""
    return msgpack.packb(_pack_floats(message.model_dump(mode="python")), use_bin_type=True)


def unpack(payload: bytes) -> dict[str, Any]:
    """Payload bytes to a plain map (float arrays as lists), without validation against a model."""
    try:
        obj = msgpack.unpackb(payload, raw=False, ext_hook=_ext_hook, strict_map_key=True)
    except DecodeError:
        raise
    except Exception as exc:  # msgpack raises several unrelated types for garbage
        raise DecodeError(f"not a msgpack payload ({type(exc).__name__}: {exc})") from None
    if not isinstance(obj, dict):
        raise DecodeError(f"payload is a msgpack {type(obj).__name__}, mimic messages are maps")
    return obj


def peek_str(payload: bytes, field: str) -> str | None:
    """A top-level non-empty string field of a payload that may not validate (e.g. a rejected goal's
    ``goal_id``, so the rejection can name it); None when the payload is not a map or has no such field."""
    try:
        value = unpack(payload).get(field)
    except DecodeError:
        return None
    return value if isinstance(value, str) and value else None


def _validation_summary(model: type[Message], exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:3]:
        where = ".".join(str(p) for p in err["loc"]) or "(message)"
        parts.append(f"{where}: {err['msg']}")
    more = exc.error_count() - len(parts)
    return f"invalid {model.SCHEMA}: " + "; ".join(parts) + (f" (+{more} more)" if more > 0 else "")


def validate(obj: dict[str, Any], model: type[M]) -> M:
    """Check a decoded map's header against ``model`` and validate its fields."""
    header = obj.get("header")
    if not isinstance(header, dict):
        raise DecodeError(f"message has no header map; expected {model.schema_id()}")
    name, version = header.get("schema_name"), header.get("version")
    if name != model.SCHEMA:
        raise DecodeError(f"wrong schema {name!r}; this input takes {model.SCHEMA!r}")
    lowest = getattr(model, "MIN_VERSION", model.VERSION)  # a schema that grew optional fields still reads older versions
    if not (isinstance(version, int) and lowest <= version <= model.VERSION):
        takes = f"version {model.VERSION}" if lowest == model.VERSION else f"versions {lowest} to {model.VERSION}"
        raise DecodeError(f"{model.SCHEMA} version {version!r} is not supported; this input takes {takes}")
    try:
        return model.model_validate(obj)
    except ValidationError as exc:
        raise DecodeError(_validation_summary(model, exc)) from None


def decode(payload: bytes, model: type[M]) -> M:
    """Decode and validate a payload as ``model``.

    Raises:
        DecodeError: garbage bytes, not a map, wrong schema or version, or invalid fields.
    """
    return validate(unpack(payload), model)


def decode_any(payload: bytes) -> Message:
    """Decode a payload as whatever registered message its header names."""
    obj = unpack(payload)
    header = obj.get("header")
    name = header.get("schema_name") if isinstance(header, dict) else None
    if name not in MESSAGES:
        raise DecodeError(f"unknown schema {name!r}; known: {', '.join(sorted(MESSAGES))}")
    return validate(obj, MESSAGES[name])


def to_json(message: Message) -> str:
    """One line of JSON for a message (what the zenoh CLI plugin prints)."""
    return json.dumps(message.model_dump(mode="json"), separators=(",", ":"))
