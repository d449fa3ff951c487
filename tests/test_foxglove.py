"""Foxglove: the live view, the 3D scene in every recording, the layout, valid MCAP summaries.

- A real `rig up --foxglove` (real time, every node; stopped with Ctrl-C once the client has
  every wanted topic) with a WebSocket client speaking
  Foxglove's protocol (`foxglove.sdk.v1`): it subscribes to every advertised channel and
  every message it receives (rig topics and the scene) validates against the JSON Schema
  the server advertised for its channel.
- A lockstep recording: every SceneUpdate entity validates against foxglove.SceneUpdate's
  schema (as stored in the file), references a frame of the recorded transform tree, and the
  tree puts the vehicle 2 m above the ground with the payload below it (z up in `map`).
- Both recordings (recorder node and lockstep) carry the profile as an attachment, and every
  SummaryOffset points to a non-empty group of records of its opcode.
"""

from __future__ import annotations

import asyncio
import io
import json
import queue
import signal
import socket
import struct
import sys
import threading
import time
from functools import cache
from pathlib import Path

import jsonschema
import pytest
import websockets
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import SummaryOffset
from mcap.stream_reader import StreamReader

from rig.fly import fly
from rig.profile import load_profile
from rig.record import PROFILE_ATTACHMENT, iter_raw
from rig.replay import replay_foxglove
from rig.viz.layout import LAYOUT_PATH, layout_json
from rig.viz.render import frame_poses
from rig.viz.scene import LOG_TOPIC, SCENE_TOPIC, TF_TOPIC, TRAIL_TOPIC, VEHICLE_TOPIC, VIZ_TOPICS

REPO_ROOT = Path(__file__).resolve().parent.parent
PROFILE = REPO_ROOT / "profiles" / "step_pid.yaml"
WANT_LIVE = {"sim/state", "sim/payload", "fc/actuators", TF_TOPIC, SCENE_TOPIC, VEHICLE_TOPIC}
STATUS: list[dict] = []  # status messages the server sent a test client (for a failure's message)


# -- helpers ----------------------------------------------------------------------------------
def summary_groups_ok(path: Path) -> list[str]:
    """Problems with the file's SummaryOffset records: each must point to a non-empty run of
    records of its group's opcode (what `mcap doctor`-style checkers verify)."""
    data = path.read_bytes()
    offsets = [r for r in StreamReader(io.BytesIO(data), skip_magic=False).records
               if isinstance(r, SummaryOffset)]
    problems = [] if offsets else ["no SummaryOffset records"]
    for so in offsets:
        name = Opcode(so.group_opcode).name
        if so.group_length == 0:
            problems.append(f"SummaryOffset points to missing group {name}")
            continue
        pos, end = so.group_start, so.group_start + so.group_length
        while pos < end:
            op, length = struct.unpack_from("<BQ", data, pos)
            if op != so.group_opcode:
                problems.append(f"group {name} holds a record of opcode {op:#x} at {pos}")
                break
            pos += 9 + length
        if pos != end:
            problems.append(f"group {name} does not end at its stated length")
    return problems


@cache
def _validator(schema_text: str) -> jsonschema.protocols.Validator:
    """A validator per schema, checked once (jsonschema.validate re-checks it every call)."""
    schema = json.loads(schema_text)
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def schemas_by_topic(path: Path) -> dict[str, tuple[str, dict]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    out = {}
    for ch in summary.channels.values():
        sc = summary.schemas.get(ch.schema_id)
        if sc is not None:
            assert sc.encoding == "jsonschema" and ch.message_encoding == "json", ch.topic
            out[ch.topic] = (sc.name, json.loads(sc.data))
    return out


async def _collect(url: str, want: set[str], timeout_s: float) -> tuple[dict, dict[str, list]]:
    """Subscribe to every channel; return the channels and up to 20 payloads per topic."""
    channels: dict[int, dict] = {}
    got: dict[str, list] = {}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None,
                                  close_timeout=1) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not want <= set(got):
            try:
                m = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed:
                break  # the run ended: the caller's assertion names what did not arrive
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "status":  # the server's word on a refused subscription, say
                    STATUS.append(d)
                if d["op"] == "advertise":
                    new = [c for c in d["channels"] if c["id"] not in channels]
                    channels.update({c["id"]: c for c in new})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in new]}))
            elif m[0] == 1:  # MessageData: opcode, subscription id (u32), log time (u64), payload
                (sub_id,) = struct.unpack_from("<I", m, 1)
                lst = got.setdefault(channels[sub_id]["topic"], [])
                if len(lst) < 20:
                    lst.append(json.loads(m[13:]))
    return {c["topic"]: c for c in channels.values()}, got


# -- (a) the live view of a real run ----------------------------------------------------------
@pytest.mark.realtime
@pytest.mark.integration
def test_live_view_serves_scene_and_state(tmp_path: Path, proc_reaper) -> None:
    out = tmp_path / "out"
    # the run lasts until the client has seen every wanted topic, then the test stops it as a
    # user would (Ctrl-C: exit 130, a clean stop). A fixed short flight raced the client: a
    # channel is advertised with its first message and subscribed after that, so on a loaded
    # machine a 6 s run once ended before viz/scene had reached the client.
    cmd = [sys.executable, "-m", "rig.cli", "up", PROFILE, "--set", "duration_s=60",
           "--set", "scenario.step_time_s=0.5", "--foxglove", "--foxglove-port", "0",
           "--out", out, "--no-plots"]
    with open(tmp_path / "stdout.txt", "wb") as fo, open(tmp_path / "stderr.txt", "wb") as fe:
        tree = proc_reaper.popen(cmd, cwd=REPO_ROOT, stdout=fo, stderr=fe)
    deadline = time.monotonic() + 60
    url_file = None
    while time.monotonic() < deadline and tree.root.poll() is None:
        found = list(out.glob("*/foxglove.json"))
        if found:
            url_file = found[0]
            break
        time.sleep(0.1)
    assert url_file is not None, (tmp_path / "stderr.txt").read_text()[-2000:]
    url = json.loads(url_file.read_text())["url"]
    assert url.startswith("ws://127.0.0.1:")
    channels, got = asyncio.run(_collect(url, WANT_LIVE, timeout_s=40))
    running = tree.root.poll() is None
    tree.root.send_signal(signal.SIGINT)
    code = tree.root.wait(timeout=60)
    stdout = (tmp_path / "stdout.txt").read_text()
    assert running, "the run ended before the client had every topic\n" + stdout[-2000:]
    assert WANT_LIVE <= set(got), (f"received {sorted(got)}; advertised {sorted(channels)}; "
                                   f"server status messages {STATUS}\n"
                                   + (tmp_path / "stderr.txt").read_text()[-2000:])
    assert code == 130, stdout[-2000:] + (tmp_path / "stderr.txt").read_text()[-2000:]
    assert f"foxglove: open {url}" in stdout
    for topic, msgs in got.items():
        ch = channels[topic]
        assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema", ch
        if topic in VIZ_TOPICS:
            assert ch["schemaName"] == VIZ_TOPICS[topic]
        validator = _validator(ch["schema"])
        for m in msgs:
            validator.validate(m)
    state = got["sim/state"][-1]
    assert len(state["position"]) == 3 and len(state["q"]) == 4
    # the recorder's file of the same run: scene recorded, profile attached, summary valid
    mcap = url_file.parent / "run.mcap"
    topics = {t for t, _m in iter_raw(mcap, list(VIZ_TOPICS))}
    assert {TF_TOPIC, SCENE_TOPIC, VEHICLE_TOPIC, TRAIL_TOPIC} <= topics
    with open(mcap, "rb") as f:
        names = [a.name for a in make_reader(f).iter_attachments()]
    assert PROFILE_ATTACHMENT in names
    assert summary_groups_ok(mcap) == []
    # the monitor samples the viewer like every node
    assert any(True for _ in iter_raw(mcap, ["monitor/foxglove"]))


def test_replay_streams_to_foxglove(lockstep_run: Path) -> None:
    """`rig replay --foxglove`: a recording at its timing (x4 here), scene rebuilt, over the
    SDK's server; the client's messages validate against the advertised schemas."""
    ready: queue.Queue[int] = queue.Queue()
    done = threading.Event()
    stats: list = []
    th = threading.Thread(target=lambda: stats.append(replay_foxglove(
        lockstep_run, port=0, speed=4.0, loop=True, max_loops=40, stop=done.is_set,
        on_ready=lambda b: ready.put(b.port))), daemon=True)
    th.start()
    try:
        port = ready.get(timeout=20)
        channels, got = asyncio.run(_collect(f"ws://127.0.0.1:{port}", {"sim/state", TF_TOPIC, SCENE_TOPIC},
                                             timeout_s=20))
    finally:
        done.set()
        th.join(timeout=20)
    assert not th.is_alive() and stats, "replay did not stop"
    assert {"sim/state", TF_TOPIC, SCENE_TOPIC} <= set(got), sorted(got)
    for topic, msgs in got.items():
        v = _validator(channels[topic]["schema"])
        for m in msgs:
            v.validate(m)
    # 2.5 s recorded at x4: the schedule's intervals are the recorded ones / 4
    assert stats[0].interval_error_p50_ms < 1.0


def test_foxglove_usage_errors(cli, tmp_path: Path) -> None:
    r = cli(["up", PROFILE, "--lockstep", "--foxglove", "--out", tmp_path])
    assert r.returncode == 2 and r.stderr.startswith("error: --foxglove:"), r.stderr
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        r = cli(["up", PROFILE, "--foxglove", "--foxglove-port", port, "--out", tmp_path])
    assert r.returncode == 2 and f"foxglove.port: 127.0.0.1:{port} is not free" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and list(tmp_path.iterdir()) == []  # nothing started


# -- (b) + (c) a lockstep recording ---------------------------------------------------------
@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("lockstep")
    prof = load_profile(PROFILE, ["duration_s=2.5", "scenario.step_time_s=1"])
    return fly(prof, d, "lockstep", analyze=False, say=lambda m: None).mcap


def test_lockstep_scene_entities_validate(lockstep_run: Path) -> None:
    schemas = schemas_by_topic(lockstep_run)
    for topic, name in VIZ_TOPICS.items():
        assert schemas[topic][0] == name
    validators = {t: _validator(json.dumps(schemas[t][1])) for t in VIZ_TOPICS}
    n_ent = 0
    tf = None
    frames_seen: set[str] = set()
    kinds: set[str] = set()
    for topic, m in iter_raw(lockstep_run, list(VIZ_TOPICS)):
        d = json.loads(m.data)
        validators[topic].validate(d)
        if topic == TF_TOPIC:
            tf = d
            continue
        for e in d.get("entities", []):
            n_ent += 1
            frames_seen.add(e["frame_id"])
            kinds |= {k for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "texts") if e[k]}
    assert n_ent > 0 and tf is not None
    assert kinds == {"arrows", "cubes", "spheres", "cylinders", "lines", "texts"}
    poses = frame_poses(tf)
    assert frames_seen <= set(poses), f"entities in frames without transforms: {frames_seen - set(poses)}"
    body, payload = poses["body"][:3, 3], poses["payload"][:3, 3]
    # z up in the viewer's frame: hovering 2 m up, the payload about a cable length below
    assert body[2] == pytest.approx(2.0, abs=0.1)
    assert body[2] - payload[2] == pytest.approx(0.5, abs=0.05)
    assert poses["body"][2, 2] < -0.99  # the body's z (FRD: down) points down in the viewer
    # 2.5 s of sim time at 30 Hz (one tick per state sample at most)
    n_tf = sum(1 for _ in iter_raw(lockstep_run, [TF_TOPIC]))
    assert 74 <= n_tf <= 76


def test_lockstep_attachments_and_summary_offsets(lockstep_run: Path) -> None:
    with open(lockstep_run, "rb") as f:
        atts = {a.name: a for a in make_reader(f).iter_attachments()}
    assert atts[PROFILE_ATTACHMENT].media_type == "application/yaml"
    assert "duration_s: 2.5" in atts[PROFILE_ATTACHMENT].data.decode()
    assert summary_groups_ok(lockstep_run) == []


def test_summary_check_catches_the_empty_attachment_group(tmp_path: Path) -> None:
    """Without an attachment the mcap writer still writes the AttachmentIndex offset."""
    from rig.record import McapRecorder

    with McapRecorder(tmp_path / "run.mcap") as rec:
        rec.write("sim/clock", b"{}", log_time_ns=1, publish_time_ns=1)
    assert "SummaryOffset points to missing group ATTACHMENT_INDEX" in summary_groups_ok(tmp_path / "run.mcap")


def test_shipped_layout_is_current_and_names_recorded_topics(lockstep_run: Path) -> None:
    """docs/foxglove/layout.json in the form the Foxglove app imports: every panel of the split
    tree has its config by id and no config is orphaned, the ids are the app's panel types (3D,
    Plot, RosOut: the SDK calls them ThreeDee and Log), and every plotted path's topic is one a
    recording carries (monitor/* only in real time)."""
    assert LAYOUT_PATH.read_text() == layout_json(), "regenerate: python -m rig.viz.layout"
    layout = json.loads(LAYOUT_PATH.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    panels = layout["configById"]
    leaves = _leaves(layout["layout"])
    assert sorted(leaves) == sorted(panels) and len(set(leaves)) == len(leaves), (leaves, list(panels))
    assert sorted(p.split("!")[0] for p in panels) == ["3D", "Plot", "Plot", "Plot", "Plot", "RosOut"]
    three_d = next(c for p, c in panels.items() if p.startswith("3D!"))
    assert three_d["followTf"] == "body" and three_d["fixedFrame"] == "map", three_d
    assert set(three_d["topics"]) == {t for t in VIZ_TOPICS if t not in (TF_TOPIC, LOG_TOPIC)}, three_d
    assert next(c for p, c in panels.items() if p.startswith("RosOut!"))["topicToRender"] == LOG_TOPIC
    recorded = {t for t, _m in iter_raw(lockstep_run)}
    text = json.dumps(layout)
    for topic in ("sim/state", "sim/payload", "companion/stats", *VIZ_TOPICS):
        if topic != TF_TOPIC:
            assert f'"{topic}' in text, topic
    paths = [s["value"] for p, c in panels.items() if p.startswith("Plot!") for s in c["paths"]]
    assert len(paths) >= 8, paths
    for path in paths:
        topic = path.split(".", 1)[0]
        assert topic in recorded or topic.startswith("monitor/"), path  # monitor: real time only


def _leaves(node: str | dict) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) == {"first", "second", "direction", "splitPercentage"}, node
    assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100, node
    return _leaves(node["first"]) + _leaves(node["second"])


def test_rig_render_draws_the_recorded_scene(cli, lockstep_run: Path, tmp_path: Path) -> None:
    """`rig render` (the tool that made docs/scene.png) through the CLI: a PNG of the recorded
    scene, not blank (the vehicle, cable and payload drawn in colour), and a bad `--span` is
    one line, exit 2."""
    import matplotlib.image as mpimg

    out = tmp_path / "scene.png"
    r = cli(["render", lockstep_run, "--out", out], timeout=120)
    assert r.returncode == 0 and f"written: {out}" in r.stdout, r.stderr
    img = mpimg.imread(out)
    assert img.shape[0] >= 300 and img.shape[1] >= 300, img.shape
    rgb = img[..., :3].reshape(-1, 3)
    colourful = (rgb.max(axis=1) - rgb.min(axis=1)) > 0.2  # not grey: the drawn scene's colours
    assert colourful.mean() > 0.002, colourful.mean()
    r = cli(["render", lockstep_run, "--span", "0"])
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--span" in r.stderr, r.stderr
