"""Wire messages: encode/decode round trips, validate(), strict decoding, JSON Schema, topics."""

from __future__ import annotations

import json
import math
import types
import typing

import jsonschema
import msgspec
import pytest

from rig import messages as m
from rig.messages import decoder_for, encode, json_schema
from rig.registry import TOPICS, type_for_topic

ALL_TYPES = sorted({t.type for t in TOPICS}, key=lambda t: t.__name__)
IDS = [t.__name__ for t in ALL_TYPES]
LENGTHS = m._LENGTHS  # field name -> required list length


def _plain(tp):
    """The type under `Annotated[...]` (the length and sign constraints)."""
    return typing.get_args(tp)[0] if typing.get_origin(tp) is typing.Annotated else tp


def _value(name: str, tp, i: int):
    """A valid, distinctive value for a field of type `tp`."""
    tp = _plain(tp)
    origin = typing.get_origin(tp)
    if tp is bool:
        return True
    if tp is int:
        return 1000 + i
    if tp is float:
        return 0.25 + i
    if tp is str:
        return f"text-{name}"
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _value(name, args[0], i)
    if origin is list:
        (item,) = typing.get_args(tp)
        n = LENGTHS.get(name, 2)
        vals = [_value(name, item, i + k) for k in range(n)]
        if typing.get_origin(item) in (typing.Union, types.UnionType) and n > 1:
            vals[1] = None  # "not controlled"
        return vals
    if origin is dict:  # counters by key (e.g. refused MAVLink frames by reason:sysid)
        return {f"key-{name}": _value(name, typing.get_args(tp)[1], i)}
    raise AssertionError(f"no sample for {name}: {tp!r}")


def sample(msg_type: type[m.Message]) -> m.Message:
    kwargs = {f.name: _value(f.name, f.type, i)
              for i, f in enumerate(msgspec.structs.fields(msg_type))}
    kwargs.update(stamp_ns=123_000_000, sent_ns=1_700_000_000_000_000_000, seq=5)
    return msg_type(**kwargs)


def _float_fields(msg_type):
    out = []
    for f in msgspec.structs.fields(msg_type):
        tp = _plain(f.type)
        args = typing.get_args(tp)
        if tp is float or (float in args):
            out.append((f.name, "scalar"))
        elif typing.get_origin(tp) is list:
            (item,) = args
            if item is float or float in typing.get_args(item):
                out.append((f.name, "list"))
    return out


@pytest.mark.parametrize("msg_type", ALL_TYPES, ids=IDS)
def test_round_trip(msg_type) -> None:
    msg = sample(msg_type)
    msg.validate()
    raw = encode(msg)
    assert isinstance(raw, bytes)
    json.loads(raw)  # plain JSON
    back = decoder_for(msg_type).decode(raw)
    assert back == msg
    assert type(back) is msg_type
    back.validate()


def test_round_trip_defaults_and_numpy() -> None:
    import numpy as np

    sp = m.TrajectorySetpoint(stamp_ns=1, velocity=[1.0, None, None])
    back = decoder_for(m.TrajectorySetpoint).decode(encode(sp))
    assert back.velocity == [1.0, None, None] and back.position == [None, None, None]
    assert back.yaw is None
    a = m.ActuatorMotors(control=np.array([0.1, 0.2, 0.3, 0.4]))
    back = decoder_for(m.ActuatorMotors).decode(encode(a))
    assert back.control == pytest.approx([0.1, 0.2, 0.3, 0.4])


def test_every_topic_type_is_covered() -> None:
    assert len(ALL_TYPES) >= 14 - 1  # monitor/* and monitor/host differ; */event etc. distinct
    for t in ALL_TYPES:
        assert issubclass(t, m.Message)


@pytest.mark.parametrize("msg_type", [t for t in ALL_TYPES if _float_fields(t)],
                         ids=[t.__name__ for t in ALL_TYPES if _float_fields(t)])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_validate_rejects_non_finite(msg_type, bad) -> None:
    for name, kind in _float_fields(msg_type):
        msg = sample(msg_type)
        if kind == "scalar":
            setattr(msg, name, bad)
        else:
            vals = list(getattr(msg, name))
            vals[0] = bad
            setattr(msg, name, vals)
        with pytest.raises(ValueError, match=name):
            msg.validate()


LIST_FIELDS = sorted({(t, f.name) for t in ALL_TYPES for f in msgspec.structs.fields(t)
                      if f.name in LENGTHS and typing.get_origin(_plain(f.type)) is list},
                     key=lambda x: (x[0].__name__, x[1]))


@pytest.mark.parametrize("msg_type,name", LIST_FIELDS, ids=[f"{t.__name__}.{n}" for t, n in LIST_FIELDS])
@pytest.mark.parametrize("delta", [-1, +1], ids=["short", "long"])
def test_validate_rejects_wrong_lengths(msg_type, name, delta) -> None:
    msg = sample(msg_type)
    vals = list(getattr(msg, name))
    vals = vals[:delta] if delta < 0 else vals + [0.0]
    setattr(msg, name, vals)
    with pytest.raises(ValueError, match=f"{name}: expected {LENGTHS[name]} values"):
        msg.validate()
    # and when it arrives that way on the wire, the decoder refuses it
    with pytest.raises(msgspec.ValidationError, match=f"length {'>=' if delta < 0 else '<='} "
                       f"{LENGTHS[name]} - at `\\$.{name}`"):
        decoder_for(msg_type).decode(encode(msg))


def test_validate_rejects_negative_seq_and_stamp() -> None:
    msg = sample(m.Heartbeat)
    msg.seq = -1
    with pytest.raises(ValueError):
        msg.validate()
    with pytest.raises(msgspec.ValidationError, match="seq"):
        decoder_for(m.Heartbeat).decode(encode(msg))
    msg = sample(m.Heartbeat)
    msg.stamp_ns = -5
    with pytest.raises(ValueError):
        msg.validate()
    with pytest.raises(msgspec.ValidationError, match="stamp_ns"):
        decoder_for(m.Heartbeat).decode(encode(msg))


def _wire(msg_type) -> dict:
    return json.loads(encode(sample(msg_type)))


def _bad_payloads():
    s = _wire(m.SimState)
    yield "not_json", m.SimState, b"\x00\xffgarbage"
    yield "truncated_json", m.SimState, encode(sample(m.SimState))[:-7]
    yield "json_array", m.SimState, b"[1, 2, 3]"
    yield "json_null", m.SimState, b"null"
    yield "string_for_list", m.SimState, json.dumps({**s, "position": "abc"}).encode()
    yield "string_for_float_item", m.SimState, json.dumps({**s, "position": [0, "x", 0]}).encode()
    yield "float_for_int", m.SimState, json.dumps({**s, "seq": 1.5}).encode()
    yield "string_for_int", m.SimState, json.dumps({**s, "stamp_ns": "12"}).encode()
    yield "bool_for_int", m.Heartbeat, json.dumps({**_wire(m.Heartbeat), "counter": True}).encode()
    yield "missing_required", m.SimState, json.dumps({k: v for k, v in s.items()
                                                      if k != "velocity"}).encode()
    ps = json.dumps({**_wire(m.PayloadState), "swing_n": 12345.5})
    assert "12345.5" in ps
    yield "number_out_of_range", m.PayloadState, ps.replace("12345.5", "1e999").encode()
    yield "nan_token", m.PayloadState, ps.replace("12345.5", "NaN").encode()
    yield "infinity_token", m.PayloadState, ps.replace("12345.5", "Infinity").encode()
    yield "int_for_str", m.FcStatus, json.dumps({**_wire(m.FcStatus), "nav_state": 3}).encode()
    yield "null_for_bool", m.FcStatus, json.dumps({**_wire(m.FcStatus), "armed": None}).encode()
    yield "string_for_bool", m.FcStatus, json.dumps({**_wire(m.FcStatus), "armed": "yes"}).encode()


BAD = list(_bad_payloads())


@pytest.mark.parametrize("msg_type,raw", [(t, r) for _, t, r in BAD], ids=[i for i, _, _ in BAD])
def test_strict_decode_rejects_wrong_types(msg_type, raw) -> None:
    # sanity: the unmodified message decodes
    decoder_for(msg_type).decode(encode(sample(msg_type)))
    with pytest.raises((msgspec.DecodeError, msgspec.ValidationError)):
        decoder_for(msg_type).decode(raw)


def test_unknown_fields_are_ignored_for_forward_compatibility() -> None:
    raw = json.dumps({**_wire(m.Heartbeat), "new_field": 1}).encode()
    assert decoder_for(m.Heartbeat).decode(raw).node == "text-node"


@pytest.mark.parametrize("msg_type", ALL_TYPES, ids=IDS)
def test_json_schema(msg_type) -> None:
    schema = json_schema(msg_type)
    assert isinstance(schema, dict)
    text = json.dumps(schema)  # serializable, as it goes into the MCAP
    assert json.loads(text) == schema
    assert schema.get("type") == "object"
    assert "properties" in schema
    fields = {f.name for f in msgspec.structs.fields(msg_type)}
    assert fields == set(schema["properties"])
    assert {"stamp_ns", "sent_ns", "seq"} <= set(schema["properties"])
    jsonschema.Draft202012Validator.check_schema(schema)
    # a real message is valid under its schema
    jsonschema.validate(json.loads(encode(sample(msg_type))), schema)


@pytest.mark.parametrize("topic,expected", [
    ("sim/state", m.SimState),
    ("sim/payload", m.PayloadState),
    ("sim/clock", m.SimClock),
    ("fc/actuators", m.ActuatorMotors),
    ("fc/odometry", m.VehicleOdometry),
    ("fc/setpoint", m.TrajectorySetpoint),
    ("fc/status", m.FcStatus),
    ("fc/acc_setpoint", m.AccSetpoint),
    ("companion/stats", m.CompanionStats),
    ("ctl", m.RunControl),
    ("monitor/fc", m.ProcessStats),
    ("monitor/companion", m.ProcessStats),
    ("monitor/monitor", m.ProcessStats),
    ("monitor/host", m.HostStats),
    ("sim/event", m.Event),
    ("fc/event", m.Event),
    ("sim/heartbeat", m.Heartbeat),
    ("recorder/heartbeat", m.Heartbeat),
    ("unknown", None),
    ("sim/unknown", None),
    ("sim/state/extra", None),
    ("monitor", None),
    ("", None),
])
def test_type_for_topic(topic, expected) -> None:
    assert type_for_topic(topic) is expected


@pytest.mark.parametrize("topic,expected", [
    ("monitor/heartbeat", m.Heartbeat),
    ("monitor/event", m.Event),
])
def test_type_for_topic_monitor_node_own_topics(topic, expected) -> None:
    """The monitor node publishes `monitor/heartbeat` (every node beats) and may publish
    `monitor/event`; these must not be taken for `monitor/<node>` ProcessStats."""
    assert type_for_topic(topic) is expected
