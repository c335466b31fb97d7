"""msgpack codec for bus messages: maps, never arrays; float arrays packed as raw float64; typed errors.

A payload is the message's fields as a msgpack map. Any sequence of four or more floats is packed
as msgpack extension type 1 holding little-endian IEEE-754 float64 values (9 bytes per float
become 8, and packing is one memcpy instead of one call per float). Decoding checks the header's
schema name and version against the model the caller expects and validates every field; any
fault raises :class:`shared.errors.DecodeError` saying what was wrong (field, message, value).

Each model gets a :class:`ModelCodec` once (cached by class): its schema name and accepted version
range, its pydantic-core validator, and an encoding plan derived from its field annotations, so
the per-message path does no schema lookups and walks no Python values it need not. The plan
produces the same map, byte for byte, as the generic walk :func:`_pack_floats` over
``model_dump()`` (a test holds the two equal for every message); a field type the plan does not
know is encoded by that generic walk.
"""

from __future__ import annotations

import json
import struct
import threading
import types
from collections.abc import Callable
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

import msgpack
from pydantic import BaseModel, ValidationError

from shared.errors import DecodeError, reason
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
    """The generic walk: every float-only sequence of ``_MIN_PACKED`` or more values anywhere in ``obj``
    becomes a float64 extension. The reference the per-model plans must equal, and their fallback."""
    if isinstance(obj, dict):
        return {k: _pack_floats(v) if isinstance(v, _CONTAINERS) else v for k, v in obj.items()}
    if isinstance(obj, (tuple, list)):
        types_ = set(map(type, obj))  # one C-level pass instead of a Python check per element
        if types_ == _FLOAT_ONLY and len(obj) >= _MIN_PACKED:
            return msgpack.ExtType(FLOAT64_EXT, _pack_f64(obj))
        if types_.isdisjoint(_CONTAINERS):
            return obj  # scalars only (e.g. 25 tracking states): msgpack packs the tuple as an array
        return [_pack_floats(v) if isinstance(v, _CONTAINERS) else v for v in obj]
    return obj


_STRUCTS = {n: struct.Struct(f"<{n}d") for n in range(_MIN_PACKED, 257)}  # compiled once: no format string per call


def _pack_f64(values: Any) -> bytes:
    packer = _STRUCTS.get(len(values))
    return packer.pack(*values) if packer is not None else struct.pack(f"<{len(values)}d", *values)


def _ext_hook(code: int, data: bytes) -> Any:
    if code != FLOAT64_EXT:
        raise DecodeError(f"unknown msgpack extension type {code}; mimic uses only type {FLOAT64_EXT} (float64 array)")
    n, rest = divmod(len(data), 8)
    if rest:
        raise DecodeError(f"float64 array extension holds {len(data)} bytes, not a multiple of 8")
    unpacker = _STRUCTS.get(n)
    return unpacker.unpack(data) if unpacker is not None else struct.unpack(f"<{n}d", data)


# -- per-model encoding plans -------------------------------------------------------------------
#
# A plan maps a validated model instance to the map _pack_floats(model_dump()) would give, reading
# the instance's field values directly. Field annotations are classified once:
#   plain      values msgpack packs as they are (str, int, float, bool, Literal, tuples and dicts of those);
#   floats     a tuple of floats (FloatArray, Vec3, fixed float tuples): packed when 4 or more long
#              (validation leaves only exact floats in them, which is _pack_floats' condition);
#   a model    a nested model: its own plan; a dict of models: a plan per value;
#   generic    anything else: _pack_floats over the value's dump.
_PLAIN = "plain"
_SCALARS = (str, int, float, bool, type(None))


def _strip(tp: Any) -> Any:
    while get_origin(tp) is Annotated:
        tp = get_args(tp)[0]
    return tp


def _is_scalar(tp: Any) -> bool:
    tp = _strip(tp)
    if get_origin(tp) is Literal:
        return all(isinstance(a, (str, int, bool)) for a in get_args(tp))
    return isinstance(tp, type) and issubclass(tp, _SCALARS) and not issubclass(tp, BaseModel)


_new_tuple = tuple.__new__


def _packed_floats(values: tuple[float, ...]) -> Any:
    """A validated float tuple as the float64 extension (4 or more values) or as it is.

    The ExtType is made with ``tuple.__new__`` (it is a namedtuple of code and data): its own
    ``__new__`` re-checks the two arguments in Python, ~0.55 µs of a ~1 µs call on this machine, and
    both are ours (code 1, bytes from struct). msgpack packs the result exactly like ``ExtType(1, data)``.
    """
    if len(values) < _MIN_PACKED:
        return values
    return _new_tuple(msgpack.ExtType, (FLOAT64_EXT, _pack_f64(values)))


def _generic(value: Any) -> Any:
    return _pack_floats(value.model_dump(mode="python") if isinstance(value, BaseModel) else value)


def _transform(tp: Any) -> Callable[[Any], Any] | str:
    """How a field of annotation ``tp`` is put in the map: ``_PLAIN`` or a function of its (non-None) value."""
    tp = _strip(tp)
    origin, args = get_origin(tp), get_args(tp)
    if origin in (Union, types.UnionType):
        present = [a for a in args if a is not type(None)]
        if len(present) == 1:
            return _transform(present[0])  # X | None: None goes through as nil (the plan skips it), a value as X
        return _PLAIN if all(_transform(a) == _PLAIN for a in present) else _generic
    if _is_scalar(tp):
        return _PLAIN
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        plan = _plan(tp)
        return plan if plan is not None else _generic
    if origin is tuple:
        items = [_strip(a) for a in args if a is not Ellipsis]
        if items and all(a is float for a in items):
            fixed_short = Ellipsis not in args and len(items) < _MIN_PACKED
            return _PLAIN if fixed_short else _packed_floats  # a Vec3 is never packed
        if all(_is_scalar(a) and a is not float for a in items):
            return _PLAIN  # strings, ints, Literals: never packed (not floats)
        return _generic
    if origin is dict and len(args) == 2 and _is_scalar(args[0]):
        if _is_scalar(args[1]):
            return _PLAIN  # a map of scalars (e.g. per-link similarity floats): a single float is never packed
        value = _transform(args[1])
        if value == _PLAIN:
            return _PLAIN
        if value is not _generic:
            return lambda d, f=value: {k: None if v is None else f(v) for k, v in d.items()}
    return _generic


_PLANS: dict[type, Callable[[Any], dict[str, Any]] | None] = {}
_MAKING = threading.RLock()  # plans and codecs are made once; two threads' first messages must not race


def _plan(model: type[BaseModel]) -> Callable[[Any], dict[str, Any]] | None:
    """The encoding plan of ``model``, or None when its dump is not a plain field map (aliases, excluded
    or computed fields, custom serialisers): those models go through the generic walk."""
    with _MAKING:
        if model not in _PLANS:
            _PLANS[model] = None  # a self-referencing model falls back to the generic walk
            _PLANS[model] = _make_plan(model)
        return _PLANS[model]


def _make_plan(model: type[BaseModel]) -> Callable[[Any], dict[str, Any]] | None:
    decorators = model.__pydantic_decorators__
    if (model.model_computed_fields or decorators.field_serializers or decorators.model_serializers
            or any(f.exclude or f.serialization_alias or f.alias for f in model.model_fields.values())
            or not all(name.isidentifier() for name in model.model_fields)):
        return None
    steps = tuple((name, _transform(field.annotation)) for name, field in model.model_fields.items())
    plan = _compile_plan(model, steps)
    plan.steps = steps  # type: ignore[attr-defined]  # for inspection: (field, _PLAIN or how it is transformed)
    return plan


def _compile_plan(model: type[BaseModel], steps: tuple[tuple[str, Callable[[Any], Any] | str], ...]) -> Callable[[Any], dict[str, Any]]:
    """The plan as one generated function returning one dict display.

    Generated rather than a loop over the steps: a loop (dict comprehension, then a pass over the
    fields to transform) cost ~1 µs more per nested model on this machine, and RobotState carries
    13 poses. The source is built only from the model's field names (identifiers, checked) and calls the
    step functions by reference; nothing from a payload goes into it.
    """
    env: dict[str, Any] = {}
    lines = ["def plan(instance):", "    d = instance.__dict__"]
    items = []
    for i, (name, step) in enumerate(steps):
        if step == _PLAIN:
            items.append(f"{name!r}: d[{name!r}]")
        else:
            env[f"step{i}"] = step
            lines.append(f"    v{i} = d[{name!r}]")
            items.append(f"{name!r}: None if v{i} is None else step{i}(v{i})")
    lines.append("    return {" + ", ".join(items) + "}")
    exec(compile("\n".join(lines), f"<codec plan of {model.__name__}>", "exec"), env)  # noqa: S102 (see docstring)
    return env["plan"]


class ModelCodec:
    """What encoding and decoding one message model needs, looked up once per model (see module docstring)."""

    __slots__ = ("model", "schema", "lowest", "highest", "takes", "_validate", "_fields")

    def __init__(self, model: type[Message]) -> None:
        self.model = model
        self.schema = model.SCHEMA
        self.highest = model.VERSION
        self.lowest = getattr(model, "MIN_VERSION", model.VERSION)  # a schema that grew optional fields still reads older versions
        self.takes = f"version {self.highest}" if self.lowest == self.highest else f"versions {self.lowest} to {self.highest}"
        self._validate = model.__pydantic_validator__.validate_python
        plan = _plan(model)
        self._fields = plan if plan is not None else (lambda m: _pack_floats(m.model_dump(mode="python")))

    def encode(self, message: Message) -> bytes:
        try:
            fields = self._fields(message)
        except KeyError:  # an instance missing a field's value (model_construct with fields left out): the dump knows
            fields = _pack_floats(message.model_dump(mode="python"))
        return msgpack.packb(fields, use_bin_type=True)

    def validate(self, obj: dict[str, Any]) -> Message:
        header = obj.get("header")
        if not isinstance(header, dict):
            raise DecodeError(f"message has no header map; expected {self.schema}/{self.highest}")
        name, version = header.get("schema_name"), header.get("version")
        if name != self.schema:
            raise DecodeError(f"wrong schema {name!r}; this input takes {self.schema!r}")
        if not (isinstance(version, int) and self.lowest <= version <= self.highest):
            raise DecodeError(f"{self.schema} version {version!r} is not supported; this input takes {self.takes}")
        try:
            return self._validate(obj)
        except ValidationError as exc:
            raise DecodeError(_validation_summary(self.model, exc)) from None


_CODECS: dict[type, ModelCodec] = {}


def codec_of(model: type[Message]) -> ModelCodec:
    """The (cached) codec of a message model."""
    codec = _CODECS.get(model)
    if codec is None:
        with _MAKING:
            codec = _CODECS.get(model)
            if codec is None:
                codec = _CODECS[model] = ModelCodec(model)
    return codec


def encode(message: Message) -> bytes:
    """Serialise a message to a msgpack map."""
    return codec_of(type(message)).encode(message)


_UNPACK_ERRORS = {"StackError": "nested too deeply"}


def unpack(payload: bytes) -> dict[str, Any]:
    """Payload bytes to a plain map (float arrays as tuples), without validation against a model."""
    try:
        obj = msgpack.unpackb(payload, raw=False, ext_hook=_ext_hook, strict_map_key=True)
    except DecodeError:
        raise
    except Exception as exc:  # msgpack raises several unrelated types for garbage
        what = str(exc) or _UNPACK_ERRORS.get(type(exc).__name__, "no detail")  # StackError says nothing itself
        raise DecodeError(f"not a msgpack payload ({type(exc).__name__}: {what})") from None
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
    """``invalid <schema>: <field path>: <what> (got <value>); ...`` for the first three faults."""
    return f"invalid {model.SCHEMA}: " + reason(exc, whole="(message)")


def validate(obj: dict[str, Any], model: type[M]) -> M:
    """Check a decoded map's header against ``model`` and validate its fields.

    Raises:
        DecodeError: no header, wrong schema, a version outside the model's range, or invalid fields.
    """
    return codec_of(model).validate(obj)  # type: ignore[return-value]


def decode(payload: bytes, model: type[M]) -> M:
    """Decode and validate a payload as ``model``.

    Raises:
        DecodeError: garbage bytes, not a map, wrong schema or version, or invalid fields.
    """
    return codec_of(model).validate(unpack(payload))  # type: ignore[return-value]


def decode_any(payload: bytes) -> Message:
    """Decode a payload as whatever registered message its header names."""
    obj = unpack(payload)
    header = obj.get("header")
    if not isinstance(header, dict):
        raise DecodeError("message has no header map (a mimic message is a map with a header naming its schema)")
    name = header.get("schema_name")
    if name not in MESSAGES:
        raise DecodeError(f"unknown schema {name!r}; known: {', '.join(sorted(MESSAGES))}")
    return codec_of(MESSAGES[name]).validate(obj)


def to_json(message: Message) -> str:
    """One line of JSON for a message (what the zenoh CLI plugin prints)."""
    return json.dumps(message.model_dump(mode="json"), separators=(",", ":"))
