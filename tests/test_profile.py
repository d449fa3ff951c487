"""Profiles: defaults, --set overrides, round trip, and bad profiles through the REAL CLI.

Each bad profile is run as `python -m rig.cli profile validate FILE` (and a few through
`rig up`): exit code 2, stderr exactly one line `error: ...` that names the key path and
what was expected, never a traceback; `rig up` must not create a run directory nor start a
node.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import psutil
import pytest
import yaml
from conftest import REPO_ROOT, run_cli_in_process

from rig.errors import ProfileError
from rig.profile import Profile, apply_overrides, load_profile, profile_from_dict, profile_schema, to_dict

ALL_YAML = sorted((REPO_ROOT / "profiles").glob("*.yaml"))
# Sweep files (a base profile and a grid) live beside the profiles; they are checked below.
SWEEPS = [p for p in ALL_YAML if "grid" in (yaml.safe_load(p.read_text()) or {})]
PROFILES = [p for p in ALL_YAML if p not in SWEEPS]


# -- defaults, overrides, round trip -----------------------------------------------------
def test_defaults_load(tmp_path: Path) -> None:
    f = tmp_path / "empty.yaml"
    f.write_text("")
    p = load_profile(f)
    assert p.name == "empty"  # the file stem when the profile does not name itself
    d = Profile()
    assert p.duration_s == d.duration_s == 20.0
    assert p.nodes.sim.physics_hz == 1000.0 and p.nodes.sim.publish_hz == 250.0
    assert p.nodes.companion.controller == "pid" and p.nodes.companion.ts_s == 0.02
    assert p.wind.mean_ned_mps == [0.0, 0.0, 0.0]
    assert p.payload.kind == "single"
    assert to_dict(p) == {**to_dict(d), "name": "empty"}


def test_profile_from_dict_of_nothing_is_defaults() -> None:
    assert to_dict(profile_from_dict({})) == to_dict(Profile())
    assert to_dict(profile_from_dict(None)) == to_dict(Profile())


def test_overrides_parse_yaml_values(tmp_path: Path) -> None:
    base = tmp_path / "base.yaml"
    base.write_text("name: base\npayload: {mass_kg: 0.3}\nexpect: {verdict: stable}\n")
    p = load_profile(base, [
        "nodes.companion.ts_s=0.03",             # float
        "seed=7",                                # int
        "duration_s=6",                          # int -> float
        "wind.mean_ned_mps=[1.5, -2, 0]",        # list
        "nodes.companion.emulation.cpu_affinity=[0]",
        "nodes.companion.controller=mpc",        # string (enum)
        "name=my run",                           # string with a space
        "zenoh.listen=[tcp/127.0.0.1:7447]",     # list of strings
        "scenario.step_velocity_mps=-1.5e+0",    # YAML 1.1 float in exponent form (needs a dot)
    ])
    assert p.nodes.companion.ts_s == 0.03
    assert p.seed == 7 and isinstance(p.seed, int)
    assert p.duration_s == 6.0 and isinstance(p.duration_s, float)
    assert p.wind.mean_ned_mps == [1.5, -2.0, 0.0]
    assert all(isinstance(v, float) for v in p.wind.mean_ned_mps)
    assert p.nodes.companion.emulation.cpu_affinity == [0]
    assert p.nodes.companion.controller == "mpc"
    assert p.name == "my run"
    assert p.zenoh.listen == ["tcp/127.0.0.1:7447"]
    assert p.scenario.step_velocity_mps == -1.5
    # values the file sets and the override does not touch survive
    assert p.payload.mass_kg == 0.3 and p.expect.verdict == "stable"


def test_override_creates_missing_mappings() -> None:
    data = apply_overrides({}, ["nodes.fc.status_hz=20", "nodes.fc.velocity_hz=25"])
    assert data == {"nodes": {"fc": {"status_hz": 20, "velocity_hz": 25}}}
    p = profile_from_dict(data)
    assert p.nodes.fc.status_hz == 20.0 and p.nodes.fc.velocity_hz == 25.0


def test_override_mapping_is_merged_not_replaced() -> None:
    """`--set nodes.companion={ts_s: 0.03}` sets ts_s and keeps the file's controller (it used
    to replace the whole mapping and silently fly the PID)."""
    d = apply_overrides({"nodes": {"companion": {"controller": "mpc", "mpc": {"q": 30}}}},
                        ["nodes.companion={ts_s: 0.03, mpc: {horizon_s: 4}}"])
    assert d == {"nodes": {"companion": {"controller": "mpc", "ts_s": 0.03,
                                         "mpc": {"q": 30, "horizon_s": 4}}}}
    # a non-mapping value still replaces
    assert apply_overrides({"zenoh": {"listen": ["a"]}}, ["zenoh.listen=[]"]) == {"zenoh": {"listen": []}}


def test_yaml_12_exponents_are_numbers(tmp_path: Path) -> None:
    f = tmp_path / "e.yaml"
    f.write_text("nodes: {companion: {ts_s: 3e-2}}\nduration_s: 1E1\n")
    p = load_profile(f)
    assert p.nodes.companion.ts_s == 0.03 and p.duration_s == 10.0


def test_override_value_with_equals_sign() -> None:
    data = apply_overrides({}, ["name=a=b"])
    assert data == {"name": "a=b"}


@pytest.mark.parametrize("path", PROFILES + [None], ids=[p.stem for p in PROFILES] + ["defaults"])
def test_resolved_profile_round_trips(path: Path | None, tmp_path: Path) -> None:
    if path is None:
        path = tmp_path / "d.yaml"
        path.write_text("{}")
    p = load_profile(path, ["nodes.companion.ts_s=0.04"])
    d = to_dict(p)
    assert profile_from_dict(d) == p
    # and through YAML text, as written to profile.yaml next to each recording
    text = yaml.safe_dump(d, sort_keys=False)
    f = tmp_path / "resolved.yaml"
    f.write_text(text)
    assert load_profile(f) == p
    assert to_dict(load_profile(f)) == d


def test_in_process_errors_are_profile_errors(tmp_path: Path) -> None:
    f = tmp_path / "x.yaml"
    f.write_text("nodes: {companion: {ts_s: fast}}\n")
    with pytest.raises(ProfileError) as ei:
        load_profile(f)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(f"{f}: nodes.companion.ts_s: expected a number")
    assert '"fast"' in msg


# -- bad profiles through the real CLI -----------------------------------------------------
# (id, file text or None for "no file", --set overrides, substrings the one error line must contain)
BAD: list[tuple[str, str | None, list[str], list[str]]] = [
    ("string_for_number", "nodes: {companion: {ts_s: fast}}", [],
     ["nodes.companion.ts_s", "expected a number", '"fast"']),
    ("list_for_mapping", "payload: [1, 2]", [], ["payload", "expected a mapping", "got a list"]),
    ("list_for_nested_mapping", "nodes: {sim: [1000]}", [],
     ["nodes.sim", "expected a mapping", "got a list"]),
    ("number_for_string", "name: 5", [], ["name", "expected text", "5"]),
    ("number_for_enum_string", "nodes: {companion: {mpc: {model: 3}}}", [],
     ["nodes.companion.mpc.model", "expected text"]),
    ("mapping_for_list", "wind: {mean_ned_mps: {n: 1}}", [],
     ["wind.mean_ned_mps", "expected a list", "got a mapping"]),
    ("string_for_list", "zenoh: {listen: tcp/127.0.0.1:7447}", [],
     ["zenoh.listen", "expected a list"]),
    ("unknown_top_level_key", "durration_s: 5", [], ["durration_s", "unknown key", "duration_s"]),
    ("unknown_nested_key", "nodes: {companion: {tss: 0.02}}", [],
     ["nodes.companion.tss", "unknown key", "ts_s"]),
    ("unknown_deep_key", "nodes: {companion: {mpc: {horizon: 3}}}", [],
     ["nodes.companion.mpc.horizon", "unknown key"]),
    ("negative_rate", "nodes: {sim: {publish_hz: -250}}", [],
     ["nodes.sim.publish_hz", "expected a number >= 10 and <= 10000", "-250"]),
    ("zero_rate", "nodes: {monitor: {rate_hz: 0}}", [],
     ["nodes.monitor.rate_hz", "expected a number >= 1 and <= 1000", "0"]),
    ("rate_above_max", "nodes: {sim: {physics_hz: 20000}}", [],
     ["nodes.sim.physics_hz", "<= 10000", "20000"]),
    ("physics_step_not_whole_ns", "nodes: {sim: {physics_hz: 3000, publish_hz: 1000}}", [],
     ["nodes.sim.physics_hz", "whole number of ns"]),
    ("publish_hz_not_dividing_physics_hz", "nodes: {sim: {publish_hz: 300}}", [],
     ["nodes.sim.publish_hz", "does not divide", "physics_hz"]),
    ("publish_hz_above_physics_hz", "nodes: {sim: {physics_hz: 500, publish_hz: 1000}}", [],
     ["nodes.sim.publish_hz", "does not divide"]),
    ("fc_velocity_hz_above_publish_hz", "nodes: {fc: {velocity_hz: 500}}", [],
     ["nodes.fc.velocity_hz", "faster than", "nodes.sim.publish_hz"]),
    ("odometry_hz_not_dividing_publish_hz", "nodes: {fc: {odometry_hz: 100}}", [],
     ["nodes.fc.odometry_hz", "does not divide", "publish_hz"]),
    ("ts_s_not_whole_ms", "nodes: {companion: {ts_s: 0.0255}}", [],
     ["nodes.companion.ts_s", "milliseconds"]),
    ("bool_for_number", "duration_s: true", [], ["duration_s", "expected a number", "got true"]),
    ("bool_for_int", "nodes: {recorder: {chunk_kib: yes}}", [],
     ["nodes.recorder.chunk_kib", "expected a whole number"]),
    ("fraction_for_int", "seed: 1.5", [], ["seed", "expected a whole number", "1.5"]),
    ("enum_payload_kind", "payload: {kind: triple}", [],
     ["payload.kind", "expected one of none, single, double", '"triple"']),
    ("enum_vehicle_name", "vehicle: {name: x500}", [],
     ["vehicle.name", "expected one of honeybee, heavy_x", '"x500"']),
    ("enum_controller", "nodes: {companion: {controller: lqr}}", [],
     ["nodes.companion.controller", "expected one of pid, mpc", '"lqr"']),
    ("enum_expect_verdict", "expect: {verdict: good}", [], ["expect.verdict", "expected one of"]),
    ("wind_mean_two_values", "wind: {mean_ned_mps: [1, 2]}", [],
     ["wind.mean_ned_mps", "expected a list of 3 values", "got a list of 2"]),
    ("wind_mean_item_not_number", "wind: {mean_ned_mps: [0, north, 0]}", [],
     ["wind.mean_ned_mps[1]", "expected a number", '"north"']),
    ("cpu_affinity_negative", "nodes: {companion: {emulation: {cpu_affinity: [0, -1]}}}", [],
     ["nodes.companion.emulation.cpu_affinity[1]", ">= 0"]),
    ("hold_min_above_hold_max", "scenario: {kind: random_steps, hold_min_s: 5, hold_max_s: 2}", [],
     ["scenario.hold_min_s", "must not exceed", "hold_max_s"]),
    ("control_horizon_above_horizon",
     "nodes: {companion: {mpc: {horizon_s: 2, control_horizon_s: 4}}}", [],
     ["nodes.companion.mpc.control_horizon_s", "must not exceed", "horizon_s"]),
    ("sparse_with_daqp", "nodes: {companion: {mpc: {formulation: sparse}}}", [],
     ["nodes.companion.mpc.solver", "daqp", "condensed", "osqp"]),
    ("enum_solver", "nodes: {companion: {mpc: {solver: qpoases}}}", [],
     ["nodes.companion.mpc.solver", "expected one of daqp, osqp"]),
    ("missing_file", None, [], ["no such profile file"]),
    ("invalid_yaml_syntax", "name: ok\nnodes:\n  sim: {physics_hz: 1000\n  fc: {}\n", [],
     ["not valid YAML", "line "]),
    ("invalid_yaml_tab", "name: ok\nseed: 1\n\tduration_s: 3\n", [], ["not valid YAML", "line 3"]),
    ("top_level_list", "- name: a\n- name: b\n", [], ["expected a mapping at the top level", "a list"]),
    ("top_level_scalar", "just text\n", [], ["expected a mapping at the top level"]),
    ("set_without_equals", "{}", ["nodes.companion.ts_s"], ["--set nodes.companion.ts_s",
                                                           "expected key.path=value"]),
    ("set_empty_key", "{}", ["=3"], ["--set =3", "expected key.path=value"]),
    ("set_empty_segment", "{}", ["nodes..companion.ts_s=0.03"],
     ["--set nodes..companion.ts_s=0.03", "empty segment"]),
    ("set_bad_segment", "{}", ["nodes.comp anion.ts_s=0.03"], ["comp anion", "key path"]),
    ("set_into_scalar", "duration_s: 5", ["duration_s.max=3"],
     ["--set duration_s.max=3", "duration_s", "not a mapping"]),
    ("set_mapping_over_default_scalar", "{}", ["duration_s.max=3"],
     ["duration_s", "expected a number", "got a mapping"]),
    ("set_unknown_key", "{}", ["nodes.companion.tss=0.03"], ["nodes.companion.tss", "unknown key"]),
    ("set_bad_value", "{}", ["nodes.companion.ts_s=fast"], ["nodes.companion.ts_s", "expected a number"]),
    ("non_finite_inf", "duration_s: .inf", [], ["duration_s", "expected a number", "inf"]),
    ("non_finite_nan", "payload: {mass_kg: .nan}", [], ["payload.mass_kg", "expected a number", "nan"]),
    ("set_non_finite", "{}", ["nodes.fc.status_hz=-.inf"], ["nodes.fc.status_hz", "-inf"]),
    ("duration_negative", "duration_s: -5", [], ["duration_s", "expected a number > 0", "-5"]),
    ("duration_zero", "duration_s: 0", [], ["duration_s", "> 0"]),
    ("seed_negative", "seed: -1", [], ["seed", "expected a whole number >= 0", "-1"]),
    ("null_for_number", "duration_s:", [], ["duration_s", "expected a number", "nothing"]),
    ("mass_above_max", "payload: {mass_kg: 50}", [], ["payload.mass_kg", "<= 5", "50"]),
    # the bad-input table (docs/faults.md)
    ("top_level_empty_list", "[]", [], ["expected a mapping at the top level", "a list"]),
    ("top_level_false", "false", [], ["expected a mapping at the top level", "got false"]),
    ("top_level_zero", "0", [], ["expected a mapping at the top level", "got 0"]),
    ("duplicate_key", "seed: 1\nseed: 2", [], ["duplicate key 'seed'", "line 2"]),
    ("name_escapes_out", "name: ../../outside", [], ["name: expected text matching", '"../../outside"']),
    ("name_300_chars", "name: " + "a" * 300, [], ["name: expected text matching"]),
    ("name_nul", 'name: "a\\0b"', [], ["name: expected text matching", "\\0"]),
    ("ts_1e-9_pid", "nodes: {companion: {controller: pid, ts_s: 1e-9}}", [],
     ["nodes.companion.ts_s", ">= 0.005 and <= 1", "1e-09"]),
    ("monitor_rate_1e-300", "nodes: {monitor: {rate_hz: 1e-300}}", [],
     ["nodes.monitor.rate_hz", ">= 1 and <= 1000", "1e-300"]),
    ("proc_std_wrong_length", "nodes: {companion: {mpc: {proc_std: [0.1]}}}", [],
     ["nodes.companion.mpc.proc_std", "a list of 2 values", "got a list of 1"]),
    ("cpu_affinity_not_on_machine", "nodes: {companion: {emulation: {cpu_affinity: [999]}}}", [],
     ["nodes.companion.emulation.cpu_affinity[0]", "a CPU this machine lets us use", "999"]),
    ("wind_1e300", "wind: {mean_ned_mps: [1e300, 0, 0]}", [],
     ["wind.mean_ned_mps[0]", ">= -50 and <= 50", "1e+300"]),
    ("set_empty_segments", "{}", ["nodes..companion.ts_s=0.03"], ["empty segment in the key path"]),
    ("non_text_key", "nodes: {3: 4}", [], ["nodes: key 3 is not a name"]),
]


def _write_case(tmp_path: Path, text: str | None) -> Path:
    f = tmp_path / "bad.yaml"
    if text is not None:
        f.write_text(text + ("\n" if not text.endswith("\n") else ""))
    return f


def _assert_one_line_error(res, must_contain: list[str], path: Path) -> str:
    assert res.returncode == 2, f"exit {res.returncode}\nstdout: {res.stdout}\nstderr: {res.stderr}"
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1, f"expected exactly one line on stderr, got:\n{res.stderr}"
    line = lines[0]
    assert line.startswith("error: "), line
    for s in must_contain:
        assert s in line, f"{s!r} not in {line!r}"
    assert str(path) in line, f"the error should name the file: {line!r}"
    return line


@pytest.mark.parametrize("text,overrides,must_contain", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_profile_validate(tmp_path: Path, text, overrides, must_contain) -> None:
    """Each bad profile through `rig profile validate`, in this process (conftest
    run_cli_in_process: 68 cases, ~1 s of start-up each as subprocesses); the UP_CASES below
    run a real `rig up` process and check that nothing started."""
    f = _write_case(tmp_path, text)
    args = ["profile", "validate", f]
    for o in overrides:
        args += ["--set", o]
    res = run_cli_in_process(args)
    _assert_one_line_error(res, must_contain, f)
    assert res.stdout == ""


UP_CASES = ["string_for_number", "unknown_nested_key", "publish_hz_not_dividing_physics_hz",
            "missing_file", "invalid_yaml_syntax", "set_into_scalar", "non_finite_inf",
            "enum_controller", "top_level_false", "duplicate_key", "name_escapes_out",
            "monitor_rate_1e-300", "cpu_affinity_not_on_machine", "wind_1e300"]


class _Res:
    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def _up_watching_children(proc_reaper, profile: Path, out: Path, overrides: list[str]):
    """Run `rig up` and watch its children while it runs; return (result, node cmdlines seen)."""
    cmd = [sys.executable, "-m", "rig.cli", "up", str(profile), "--out", str(out), "--quiet",
           "--no-plots"]
    for o in overrides:
        cmd += ["--set", o]
    tree = proc_reaper.popen(cmd, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    nodes_seen: list[str] = []
    deadline = time.monotonic() + 60
    while tree.root.poll() is None and time.monotonic() < deadline:
        for k in tree.snapshot():
            try:
                cmdline = " ".join(k.cmdline())
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                continue
            if "nodes." in cmdline:
                nodes_seen.append(cmdline)
        time.sleep(0.01)
    try:
        stdout, stderr = tree.root.communicate(timeout=max(1.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        pytest.fail("rig up with a bad profile did not exit within 60 s")
    nodes_seen += [c for c in tree.cmdlines.values() if "nodes." in c]
    # node names only, for a readable assertion message
    names = sorted({w for c in nodes_seen for w in c.split() if w.startswith("nodes.")})
    return _Res(tree.root.returncode, stdout, stderr), names


@pytest.mark.parametrize("case", UP_CASES)
def test_bad_profile_up(case: str, tmp_path: Path, proc_reaper) -> None:
    """`rig up` with a bad profile: one-line error, exit 2, no run dir, no node started."""
    _, text, overrides, must_contain = next(c for c in BAD if c[0] == case)
    f = _write_case(tmp_path, text)
    out = tmp_path / "out"
    res, nodes_seen = _up_watching_children(proc_reaper, f, out, overrides)
    _assert_one_line_error(res, must_contain, f)
    assert not nodes_seen, f"node processes were started: {nodes_seen}"
    # no run directory: --out is either absent or empty
    assert not out.exists() or not any(out.iterdir()), list(out.rglob("*"))


def test_up_unknown_node_is_one_line_error(cli, tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = cli(["up", REPO_ROOT / "profiles/step_pid.yaml", "--only", "gps", "--out", out, "--quiet"])
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "gps" in lines[0], res.stderr
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("override,needle", [
    ("zenoh.config_file={tmp}/nope.json5", "nope.json5"),
    ("zenoh.listen=[tcp/0.0.0.0:17447]", "tcp/0.0.0.0:17447"),
    ("zenoh.listen=[tcp/192.168.77.1:17447]", "tcp/192.168.77.1:17447"),
], ids=["missing_zenoh_config_file", "listen_any_without_flag", "listen_lan_without_flag"])
def test_up_bad_zenoh_settings_rejected_before_start(override: str, needle: str, tmp_path: Path,
                                                      proc_reaper) -> None:
    """Zenoh settings in a profile that cannot work (a config file that does not exist, a
    non-loopback endpoint without --listen/--connect) are user errors: one line, exit 2, and
    -- like every other bad profile -- no run directory and no node started."""
    out = tmp_path / "out"
    res, nodes_seen = _up_watching_children(
        proc_reaper, REPO_ROOT / "profiles/step_pid.yaml", out,
        [override.format(tmp=tmp_path), "duration_s=2"])
    assert "Traceback" not in res.stderr, res.stderr
    assert res.returncode == 2, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], res.stderr
    assert not nodes_seen, f"node processes were started: {nodes_seen}"
    assert not out.exists() or not any(out.iterdir()), list(out.rglob("*"))


# -- schema and shipped profiles ---------------------------------------------------------------
def test_schema_cli_prints_json_schema(cli) -> None:
    res = cli(["profile", "schema"])
    assert res.returncode == 0, res.stderr
    schema = json.loads(res.stdout)
    assert schema["type"] == "object"
    assert schema["additionalProperties"] is False
    assert set(schema["properties"]) == set(Profile.__struct_fields__)

    def ref(node: dict) -> dict:
        return schema["$defs"][node["$ref"].rsplit("/", 1)[1]] if "$ref" in node else node

    # nested mappings are closed too
    nodes = ref(schema["properties"]["nodes"])
    assert nodes["additionalProperties"] is False
    companion = ref(nodes["properties"]["companion"])
    assert companion["additionalProperties"] is False
    # descriptions and bounds come from the schema's Meta
    ts = companion["properties"]["ts_s"]
    assert ts["minimum"] == 0.005 and ts["maximum"] == 1 and ts["default"] == 0.02
    assert "sample time" in ts["description"]
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema == profile_schema()


@pytest.mark.parametrize("path", PROFILES, ids=[p.stem for p in PROFILES])
def test_schema_accepts_shipped_profile(path: Path) -> None:
    jsonschema.validate(yaml.safe_load(path.read_text()), profile_schema())


def test_schema_rejects_unknown_key() -> None:
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"nodes": {"companion": {"tss": 0.02}}}, profile_schema())


def test_there_are_shipped_profiles() -> None:
    assert PROFILES, "profiles/*.yaml is empty"


@pytest.mark.parametrize("path", PROFILES, ids=[p.stem for p in PROFILES])
def test_shipped_profile_validates(cli, path: Path) -> None:
    res = cli(["profile", "validate", path])
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    assert "ok" in res.stdout


def test_validate_print_gives_resolved_profile(cli, tmp_path: Path) -> None:
    res = cli(["profile", "validate", REPO_ROOT / "profiles/step_pid.yaml", "--print",
               "--set", "seed=9"])
    assert res.returncode == 0, res.stderr
    data = yaml.safe_load(res.stdout)
    assert data["seed"] == 9
    assert profile_from_dict(data) == load_profile(REPO_ROOT / "profiles/step_pid.yaml", ["seed=9"])


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_shipped_sweep_validates(path: Path) -> None:
    """Every shipped sweep file loads, and every point's profile validates."""
    from rig.analysis.sweep import load_sweep, points

    cfg = load_sweep(path)
    assert points(cfg)
