"""rig/registry.py is the one table of topics and nodes: each fact in it once, and the code's
publishers, the router's ACL and the message module agree with it."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import msgspec

from rig import messages, registry
from rig.access import PUBLISHES

ROOT = Path(__file__).resolve().parent.parent


def _published_literals() -> list[tuple[str, str]]:
    """(file, key) of every `.publisher("literal", ...)` and f-string key in rig/ and nodes/."""
    out = []
    for path in [*(ROOT / "rig").rglob("*.py"), *(ROOT / "nodes").glob("*.py")]:
        for call in ast.walk(ast.parse(path.read_text())):
            if (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                    and call.func.attr == "publisher" and call.args):
                arg = call.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    out.append((path.name, arg.value))
                elif isinstance(arg, ast.JoinedStr):  # f"{name}/heartbeat": its fixed tail
                    tail = "".join(v.value for v in arg.values if isinstance(v, ast.Constant))
                    out.append((path.name, "x" + tail if tail.startswith("/") else tail))
    return out


def test_every_published_key_is_in_the_registry() -> None:
    found = _published_literals()
    assert len(found) >= 15  # the scan sees the nodes' publishers
    unknown = [(f, k) for f, k in found if registry.topic(k) is None and not k.startswith("mavlink/")]
    assert not unknown, unknown


def test_every_message_type_has_a_topic() -> None:
    structs = {c for _n, c in inspect.getmembers(messages, inspect.isclass)
               if issubclass(c, messages.Message) and c is not messages.Message
               and c.__module__ == messages.__name__}
    assert structs - {t.type for t in registry.TOPICS} == set()
    assert all(issubclass(t.type, msgspec.Struct) for t in registry.TOPICS)


def test_acl_is_the_registry_each_node_its_own_keys() -> None:
    assert PUBLISHES == registry.acl_table()
    assert PUBLISHES["fc"] == ("fc/actuators", "fc/odometry", "fc/status", "fc/acc_setpoint",
                               "mavlink/setpoint", "mavlink/fc", "mavlink/gcs", "fc/event",
                               "fc/heartbeat")
    assert "fc/setpoint" in PUBLISHES["companion"] and "fc/setpoint" not in PUBLISHES["fc"]
    assert PUBLISHES["viewer"] == ()
    for role in registry.PROCESS_NODES:  # no node may put another's heartbeat or event
        others = [k for k in PUBLISHES[role] if k.endswith(("/event", "/heartbeat"))]
        assert others == [f"{role}/event", f"{role}/heartbeat"], (role, others)
    for t in registry.TOPICS:
        assert t.publisher == registry.EVERY_NODE or t.publisher in registry.ROLES, t


def test_lookup_patterns_and_publishers() -> None:
    assert registry.type_for_topic("monitor/fc") is messages.ProcessStats
    assert registry.type_for_topic("monitor/host") is messages.HostStats
    assert registry.type_for_topic("monitor_b/host") is messages.HostStats
    assert registry.type_for_topic("monitor/heartbeat") is messages.Heartbeat
    assert registry.type_for_topic("nope/nope/nope") is None
    assert registry.publisher_of("fc/setpoint") == "companion"
    assert registry.publisher_of("sim/heartbeat") == "sim"
    assert registry.RIG_NODES == ("recorder", "monitor", "sim", "fc", "companion")
    assert registry.CONTROL_TOPICS == {"sim/state", "sim/payload", "fc/actuators",
                                       "fc/odometry", "fc/setpoint"}
