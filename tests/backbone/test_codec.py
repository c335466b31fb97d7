"""The msgpack codec: round trips, compact float arrays, and typed errors for every kind of garbage."""

from __future__ import annotations

import math

import msgpack
import pytest

from shared import codec
from shared.errors import DecodeError
from shared.messages import MESSAGES, JointCommand, SkeletonFrame

from backbone_samples import samples, topic_samples

SAMPLES = samples()


@pytest.mark.parametrize("schema", sorted(MESSAGES))
def test_every_message_round_trips_through_msgpack(schema):
    message = SAMPLES[schema]
    decoded = codec.decode(codec.encode(message), type(message))
    assert decoded == message


@pytest.mark.parametrize("schema", sorted(MESSAGES))
def test_payloads_are_msgpack_maps_with_a_header(schema):
    obj = msgpack.unpackb(codec.encode(SAMPLES[schema]), raw=False, ext_hook=lambda c, d: (c, d))
    assert isinstance(obj, dict)
    assert obj["header"]["schema_name"] == schema


def test_float_arrays_are_packed_as_raw_float64():
    frame = SAMPLES["mimic.SkeletonFrame"]
    payload = codec.encode(frame)
    obj = msgpack.unpackb(payload, raw=False, ext_hook=lambda c, d: msgpack.ExtType(c, d))
    ext = obj["positions_camera"]
    assert isinstance(ext, msgpack.ExtType) and ext.code == codec.FLOAT64_EXT and len(ext.data) == 75 * 8
    naive = msgpack.packb(frame.model_dump(mode="python"))
    assert len(payload) < len(naive)


def test_decode_any_picks_the_model_named_in_the_header():
    for message in SAMPLES.values():
        assert type(codec.decode_any(codec.encode(message))) is type(message)


@pytest.mark.parametrize(
    "payload, fragment",
    [
        (b"\xc1\xff\x00garbage", "not a msgpack payload"),
        (msgpack.packb([1, 2, 3]), "mimic messages are maps"),
        (msgpack.packb({"a": 1}), "no header"),
        (msgpack.packb({"header": {"schema_name": "mimic.FootContacts", "version": 1}}), "wrong schema"),
        (msgpack.packb({"header": {"schema_name": "mimic.SkeletonFrame", "version": 99}}), "version 99 is not supported"),
        (msgpack.packb({"x": msgpack.ExtType(42, b"")}), "unknown msgpack extension type 42"),
    ],
)
def test_garbage_raises_decode_error_saying_what_is_wrong(payload, fragment):
    with pytest.raises(DecodeError, match=fragment):
        codec.decode(payload, SkeletonFrame)


def test_nan_in_a_float_array_is_rejected_with_the_field_named():
    obj = SAMPLES["mimic.SkeletonFrame"].model_dump(mode="python")
    obj["positions_camera"] = (math.nan,) + obj["positions_camera"][1:]
    with pytest.raises(DecodeError, match="positions_camera"):
        codec.decode(codec.msgpack.packb(codec._pack_floats(obj)), SkeletonFrame)


def test_unknown_joint_name_is_rejected_listing_the_valid_ones():
    obj = SAMPLES["mimic.JointCommand"].model_dump(mode="python")
    obj["names"] = ("LElbow",) + obj["names"][1:]
    with pytest.raises(DecodeError, match="unknown nao joint.*LElbow.*HeadYaw"):
        codec.decode(codec.msgpack.packb(codec._pack_floats(obj)), JointCommand)


def test_extra_fields_are_rejected_not_silently_dropped():
    obj = SAMPLES["mimic.FootContacts"].model_dump(mode="python")
    obj["lefty"] = True
    with pytest.raises(DecodeError, match="lefty"):
        codec.decode(msgpack.packb(obj), type(SAMPLES["mimic.FootContacts"]))


def test_peek_str_reads_a_string_field_of_a_payload_that_does_not_validate():
    import msgpack

    assert codec.peek_str(msgpack.packb({"goal_id": "g7", "position_base": "nonsense"}), "goal_id") == "g7"
    assert codec.peek_str(msgpack.packb({"goal_id": 7}), "goal_id") is None
    assert codec.peek_str(msgpack.packb({"goal_id": ""}), "goal_id") is None
    assert codec.peek_str(msgpack.packb(["goal_id", "g7"]), "goal_id") is None
    assert codec.peek_str(b"\xc1garbage", "goal_id") is None


def _payload(obj: dict) -> bytes:
    return codec.msgpack.packb(codec._pack_floats(obj))


def _older(schema: str, version: int, field: str) -> dict:
    """A sample message as its older ``version`` wrote it: the header says so and ``field`` is absent."""
    obj = SAMPLES[schema].model_dump(mode="python")
    old = {**obj, "header": {**obj["header"], "version": version}}
    old.pop(field, None)
    return old


def test_a_schema_that_grew_an_optional_field_still_reads_its_older_version_and_nothing_else():
    """JointTargets v2 added torso_tilt (optional): a v1 payload without it decodes (torso_tilt None);
    versions 0 and 3 are refused."""
    from shared.messages import JointTargets

    assert SAMPLES["mimic.JointTargets"].header.version == JointTargets.VERSION == 2
    v1 = _older("mimic.JointTargets", 1, "torso_tilt")
    decoded = codec.decode(_payload(v1), JointTargets)
    assert decoded.torso_tilt is None and decoded.header.version == 1
    for version in (0, 3):
        bad = {**v1, "header": {**v1["header"], "version": version}}
        with pytest.raises(DecodeError, match=f"version {version} is not supported; this input takes versions 1 to 2"):
            codec.decode(_payload(bad), JointTargets)


def test_joint_waypoints_v3_adds_policy_steps_and_still_reads_v2():
    """JointWaypoints v3 added policy_steps (optional, where the policy's waypoints end): a v2 payload
    decodes with None; a policy_steps at or past the last waypoint is refused."""
    from shared.messages import JointWaypoints

    obj = SAMPLES["mimic.JointWaypoints"].model_dump(mode="python")
    assert obj["header"]["version"] == JointWaypoints.VERSION == 3
    decoded = codec.decode(_payload(_older("mimic.JointWaypoints", 2, "policy_steps")), JointWaypoints)
    assert decoded.policy_steps is None and decoded.header.version == 2
    rows = len(obj["waypoints"]) // len(obj["names"])
    assert codec.decode(_payload({**obj, "policy_steps": rows - 1}), JointWaypoints).policy_steps == rows - 1
    for bad_steps in (rows, -1):
        with pytest.raises(DecodeError, match="policy_steps"):
            codec.decode(_payload({**obj, "policy_steps": bad_steps}), JointWaypoints)
