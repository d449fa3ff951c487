"""Bad input of every kind: exit 2, one line naming the key or file, nothing started, nothing
written. The rows of docs/faults.md ("bad input") name these tests.

The property-based test drives `load_profile` (the check `rig up` makes before anything
starts) with 10,000 generated profile documents and `--set` lists: each ends as a Profile
(exit 0) or a one-line ProfileError (exit 2), never another exception. It prints its counts
(valid, and invalid by kind of error). A handful of its cases go through the real CLI.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import msgspec
import pytest
import yaml
from conftest import REPO_ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rig.errors import ProfileError
from rig.profile import Profile, load_profile, to_dict

OK = REPO_ROOT / "profiles" / "step_pid.yaml"


def _one_line(res, *needles: str) -> str:
    assert res.returncode == 2, f"exit {res.returncode}\nstdout: {res.stdout}\nstderr: {res.stderr}"
    assert "Traceback" not in res.stderr + res.stdout, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# -- files that are not profiles ----------------------------------------------------------
@pytest.mark.parametrize(("make", "needle"), [
    (lambda p: p.mkdir(), "is a directory"),
    (lambda p: os.mkfifo(p), "not a regular file"),
    (lambda p: p.write_bytes(b"name: \xff\xfe\n"), "not UTF-8"),
    (lambda p: p.write_text("a: " + "[" * 1500 + "]" * 1500 + "\n"), "nested deeper than 32"),
    (lambda p: p.write_text("".join("  " * i + f"k{i}:\n" for i in range(1100))), "nested deeper"),
    (lambda p: p.write_text("seed: 1\nseed: 2\n"), "duplicate key 'seed'"),
], ids=["directory", "fifo", "not_utf8", "deep_list", "deep_mapping", "duplicate_key"])
def test_profile_file_refused(make, needle: str, cli, tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    make(f)
    _one_line(cli(["profile", "validate", f], timeout=20), str(f), needle)


@pytest.mark.parametrize(("body", "needle"), [
    (b"base: x\xff\n", "not UTF-8"),
    (b"grid: " + b"[" * 1500 + b"]" * 1500 + b"\n", "nested deeper than 32"),
    (b"base: step_pid.yaml\nbase: step_mpc.yaml\n", "duplicate key 'base'"),
    (b"[]\n", "expected a mapping at the top level"),
    (b"name: ../up\nbase: step_pid.yaml\n", "name: expected text matching"),
], ids=["not_utf8", "deep", "duplicate_key", "top_level_list", "name_escapes"])
def test_sweep_file_refused(body: bytes, needle: str, cli, tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_bytes(body)
    out = tmp_path / "out"
    _one_line(cli(["sweep", f, "--out", out], timeout=30), str(f), needle)
    assert not out.exists()


# -- rig up's flags: refused before anything starts, no run folder -----------------------
def _regular_file(tmp: Path) -> Path:
    f = tmp / "afile"
    f.write_text("x")
    return f


class _Res:
    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def _up(proc_reaper, args: list[str], profile: Path = OK) -> tuple[_Res, list[str]]:
    """`rig up PROFILE ARGS`, watching its children; (result, node command lines seen)."""
    cmd = [sys.executable, "-m", "rig.cli", "up", str(profile), "--quiet", "--no-plots", *args]
    tree = proc_reaper.popen(cmd, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    seen: list[str] = []
    while tree.root.poll() is None:
        seen += [c for c in tree.cmdlines.values() if "-m nodes." in c]
        tree.snapshot()
        time.sleep(0.01)
    try:
        stdout, stderr = tree.root.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("rig up with bad input did not exit within 60 s")
    seen += [c for c in tree.cmdlines.values() if "-m nodes." in c]
    return _Res(tree.root.returncode, stdout, stderr), seen


@pytest.mark.parametrize(("args", "needle"), [
    (["--out", "{file}"], "not a directory"),
    (["--out", "/sys/rig_readonly"], "--out /sys/rig_readonly: cannot create the run folder"),
    (["--listen", "garbage"], "--listen: 'garbage' is not a Zenoh endpoint"),
    (["--connect", "tcp/127.0.0.1:99999"], "is not a Zenoh endpoint"),
    (["--ns", "*"], "--ns '*': expected 1-64 letters"),
    (["--ns", "a/b"], "--ns 'a/b'"),
    (["--lockstep", "--only", "sim"], "--lockstep runs every node in this one process: --only"),
    (["--lockstep", "--connect", "tcp/127.0.0.1:7447"], "--connect does not apply"),
    (["--set", "nodes..companion.ts_s=0.03"], "an empty segment in the key path"),
    (["--set", "nodes.companion.ts_s=1e-9"], "nodes.companion.ts_s: expected a number >= 0.005"),
    (["--set", "payload.mass_kg=5"], "payload.mass_kg: the honeybee cannot hover with a 5 kg payload"),
], ids=["out_regular_file", "out_read_only", "listen_garbage", "connect_bad_port", "ns_wildcard",
        "ns_slash", "lockstep_only", "lockstep_connect", "set_empty_segment", "ts_1e-9",
        "payload_too_heavy"])
def test_up_flag_refused_nothing_started(args: list[str], needle: str, tmp_path: Path,
                                         proc_reaper) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    args = [a.replace("{file}", str(afile)) for a in args]
    out = tmp_path / "out"
    res, nodes = _up(proc_reaper, args if "--out" in args else [*args, "--out", str(out)])
    _one_line(res, needle)
    assert not nodes, nodes
    assert not out.exists(), list(out.rglob("*"))
    assert afile.read_text() == "x"


# -- recordings: replay, identify, recover ------------------------------------------------
@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real 3 s recording (lockstep: MuJoCo, the fc, the PID, the MCAP writer)."""
    out = tmp_path_factory.mktemp("rec")
    res = subprocess.run([sys.executable, "-m", "rig.cli", "up", str(OK), "--lockstep", "--set",
                          "duration_s=3", "--out", str(out), "--quiet", "--no-plots"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    (run,) = out.iterdir()
    return run / "run.mcap"


def _foo_mcap(path: Path) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("/foo", "json", w.register_schema("s", "jsonschema", b"{}"))
        for i in range(10):
            w.add_message(cid, log_time=i * 1_000_000, publish_time=i, data=b"{}")
        w.finish()
    return path


def test_replay_foreign_topic_refused_before_any_router(cli, tmp_path: Path) -> None:
    f = _foo_mcap(tmp_path / "foo.mcap")
    res = cli(["replay", f], timeout=30)
    _one_line(res, str(f), "topic '/foo' is not a rig topic")
    assert "replaying on" not in res.stdout  # the router was never opened


@pytest.mark.parametrize(("args", "needle"), [
    (["--speed", "nan"], "--speed: expected a number > 0 and <= 1000, got nan"),
    (["--speed", "0"], "--speed"),
    (["--ns", "*"], "--ns '*'"),
], ids=["speed_nan", "speed_zero", "ns_wildcard"])
def test_replay_bad_flag(args, needle, recording: Path, cli) -> None:
    res = cli(["replay", recording, *args], timeout=30)
    _one_line(res, needle)
    assert "replaying on" not in res.stdout


def test_replay_not_an_mcap_refused_before_any_router(cli, tmp_path: Path) -> None:
    f = tmp_path / "x.mcap"
    f.write_text("not an mcap")
    res = cli(["replay", f], timeout=30)
    _one_line(res, str(f), "not an MCAP file")
    assert "replaying on" not in res.stdout


@pytest.mark.parametrize(("args", "needle"), [
    (["--ts", "nan"], "--ts: expected a number > 0 and <= 1, got nan"),
    (["--ts", "inf"], "--ts"),
    (["--ts", "1e-4"], "--ts 0.0001 s is finer than the recorded odometry (8.0 ms a sample)"),
    (["--q", "1:100000000000", "--pareto"], "--q: expected start:stop:step"),
], ids=["ts_nan", "ts_inf", "ts_1e-4", "q_huge_range"])
def test_identify_bad_flag(args, needle, recording: Path, cli, tmp_path: Path) -> None:
    res = cli(["identify", recording, "-o", tmp_path / "m.npz", "--no-plot", *args], timeout=60)
    _one_line(res, needle)
    assert not (tmp_path / "m.npz").exists()


def test_recover_never_overwrites(recording: Path, cli, tmp_path: Path) -> None:
    before = recording.read_bytes()
    _one_line(cli(["recover", recording, "-o", recording]), "is the input itself")
    other = tmp_path / "other.mcap"
    other.write_text("keep me")
    _one_line(cli(["recover", recording, "-o", other]), "exists; will not overwrite it")
    _one_line(cli(["recover", recording, "-o", tmp_path]), "is a directory")
    assert recording.read_bytes() == before and other.read_text() == "keep me"


def test_recover_mid_file_corruption_is_not_called_truncation(recording: Path, cli,
                                                              tmp_path: Path) -> None:
    from mcap.reader import make_reader

    with open(recording, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 2, "the recording needs two chunks to damage one mid-file"
    data = bytearray(recording.read_bytes())
    at = chunks[len(chunks) // 2].chunk_start_offset  # a middle chunk's record: opcode, length
    data[at + 1:at + 9] = b"\xff" * 8  # an absurd record length: a damaged record, not an EOF
    part = tmp_path / "run.mcap.part"
    part.write_bytes(bytes(data))
    res = cli(["recover", part], timeout=30)
    assert res.returncode == 0, res.stderr
    assert "input was truncated" not in res.stdout + res.stderr
    assert "is damaged: a corrupt record ending near byte" in res.stderr, res.stderr
    assert "not a truncated tail" in res.stderr and "bytes after it are not recovered" in res.stderr
    assert (tmp_path / "run.mcap").is_file()


# -- the property: 10,000 generated profiles and --set lists ------------------------------
FUZZ_EXAMPLES = int(os.environ.get("RIG_FUZZ_EXAMPLES", "10000"))
DEFAULTS = to_dict(Profile())


def _leaves(d: dict, prefix: str = "") -> list[tuple[str, object]]:
    out = []
    for k, v in d.items():
        path = f"{prefix}.{k}" if prefix else k
        out += _leaves(v, path) if isinstance(v, dict) else [(path, v)]
    return out


LEAVES = _leaves(DEFAULTS)
MAPPINGS = sorted({p.rsplit(".", 1)[0] for p, _ in LEAVES if "." in p})
LITERALS = sorted({v for _, v in LEAVES if isinstance(v, str)} | {"pid", "mpc", "double", "none",
                   "uart", "mavlink", "havokc", "sparse", "random_steps", "history", "stable"})
PATHS = [p for p, _ in LEAVES] + MAPPINGS

# Cheap draws: hypothesis picks indices into fixed pools of paths and values (drawing rich
# values itself costs ~100x the check). Indices shrink to the first entries: a failure
# shrinks to the smallest document that shows it.
_POOL_TEXT = ["", "x", "fast", "pid", "mpc", " ", "a\nb", "a\x00b", "é∞", "../x", "a" * 300,
              "1e-9", "nan", ".inf", "{ts_s: 0.03}", "[1, 2]", "- a", "*", "a/b", "true", "~"]
POOL: list[object] = sorted({repr(v): v for v in (
    [v for _, v in LEAVES] + LITERALS + _POOL_TEXT
    + [None, True, False, 0, 1, -1, 2, 3, 50, 1000, 10**6, 2**31, 2**64, -2**63, 10**30]
    + [0.0, -0.0, 1e-9, 1e-300, 0.005, 0.02, 0.0255, 0.5, 1.0, 2.5, 100.0, 300.0, 500.0, 3000.0,
       7200.0, 1e300, -1e300,
       float("nan"), float("inf"), float("-inf")]
    + [[], [0], [0.0, 0.0], [0.0, 0.0, 0.0], [1e300, 0, 0], [999], [0, 1], [-1], [0.001, 0.0005],
       [0.001, 0.0005, 1], ["a"], [[1]], {}, {"ts_s": 0.03}, {"x": 1}, {"controller": "mpc"},
       {1: 2}, {None: 1}, {"a": {"b": {"c": {}}}}])}.values(), key=repr)
RAW = ["", "[]", "false", "0", "~", "- a\n- b", "a: [1, 2", "\tname: x", "name: x\nname: y",
       "a: b: c", "{", "&a [*a]", "? [1]\n: 2", "!!python/object:os.system x", "%YAML 1.1\n---\na: 1",
       "---\na: 1\n---\nb: 2", "a: " + "[" * 40 + "]" * 40, "nodes: !!binary aGk=", "\x00",
       "seed: 0x1F", "seed: 1_000", "duration_s: 1e3", "duration_s: 1.0e+3", "name: 'a\x07'"]
MANGLES = ("", "", "", "", "unknown", "empty", "moved")


def _mangle(p: str, how: str) -> str:
    if how == "unknown":
        return p + ".x"
    if how == "empty":
        return p.replace(".", "..", 1) if "." in p else "." + p
    if how == "moved":
        return "nodes." + p.rsplit(".", 1)[-1]
    return p


def _put(d: dict, path: str, value: object) -> None:
    keys = [k for k in path.split(".") if k]
    node = d
    for k in keys[:-1]:
        if not isinstance(node.get(k), dict):
            node[k] = {}
        node = node[k]
    if keys:
        node[keys[-1]] = value


def _edit(b: bytes) -> tuple[str, object]:
    """Three bytes: which key (PATHS), which value (POOL), how the key is mangled."""
    return _mangle(PATHS[b[0] * len(PATHS) // 256], MANGLES[b[2] % len(MANGLES)]), POOL[b[1] * len(POOL) // 256]


def _as_set(b: bytes) -> str:
    """Four bytes: an edit as `--set key=value`; 1 in 16 each `key=<str(value)>`, `key`, `=value`."""
    p, v = _edit(b[:3])
    value = msgspec.json.encode(v).decode() if _jsonable(v) else str(v)
    return {13: f"{p}={v}", 14: p, 15: f"={value}"}.get(b[3] % 16, f"{p}={value}")


DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def case(blob: bytes) -> tuple[str, list[str]]:
    """A profile document and a --set list, a pure function of 40 bytes hypothesis draws (a
    single draw per case is what keeps 10,000 cases within seconds; the bytes shrink toward
    zeros, i.e. the first key, the first value, no mangling, no overrides)."""
    b = blob.ljust(40, b"\0")
    kind, n_edits, n_sets = b[0] % 7, b[1] % 6, b[2] % 4
    if kind == 5:  # text that is not a valid profile file
        text = RAW[b[3] * len(RAW) // 256]
    elif kind == 6:  # a scalar, list or odd mapping at the top
        text = yaml.dump(POOL[b[3] * len(POOL) // 256], Dumper=DUMPER)
    else:  # a profile with a few keys set, valid or not
        doc: dict = {}
        for i in range(n_edits):
            _put(doc, *_edit(b[4 + 3 * i:7 + 3 * i]))
        text = yaml.dump(doc, Dumper=DUMPER, allow_unicode=True)
    return text, [_as_set(b[20 + 4 * i:24 + 4 * i]) for i in range(n_sets)]


def _jsonable(v: object) -> bool:
    try:
        msgspec.json.encode(v)
        return True
    except (TypeError, msgspec.EncodeError, OverflowError):
        return False


ERROR_KINDS = [  # first match names the kind of a ProfileError
    ("yaml", r"not valid YAML|not UTF-8|NUL character"), ("top_level", r"at the top level"),
    ("set_syntax", r"--set .*(expected key\.path=value|segment|not a mapping)"),
    ("unknown_key", r"unknown key"), ("key_type", r"is not a name"),
    ("enum", r"expected one of"), ("number", r"expected a (whole )?number"),
    ("list", r"expected a list"), ("mapping", r"expected a mapping"), ("text", r"expected text"),
    ("bool", r"expected true or false"),
    ("cross_field", r"divide|faster than|whole number of|must not exceed|only the pid|needs cpu|CPU this"),
]


def _kind(msg: str) -> str:
    return next((k for k, rx in ERROR_KINDS if re.search(rx, msg)), "other")


BATCH = 100  # cases per hypothesis example (one 4,000-byte draw): the engine's overhead, shared
CASE_BYTES = 40


def test_fuzz_profiles_and_overrides_exit_0_or_one_line(tmp_path: Path, cli) -> None:
    shm = Path("/dev/shm")
    f = (shm if shm.is_dir() and os.access(shm, os.W_OK) else tmp_path) / f"rig_fuzz_{os.getpid()}.yaml"
    counts: Counter[str] = Counter()
    samples: dict[str, tuple[str, list[str]]] = {}

    def check(text: str, sets: list[str]) -> None:
        f.write_text(text, encoding="utf-8")
        try:
            load_profile(f, sets)  # what `rig up` runs before it starts anything
        except ProfileError as exc:
            msg = str(exc)
            assert "\n" not in msg and "\r" not in msg, msg
            assert msg.startswith(str(f)), msg  # names the file (and then the key or --set)
            kind = "invalid: " + _kind(msg)
            assert kind != "invalid: other", msg
        else:
            kind = "valid"
        counts[kind] += 1
        samples.setdefault(kind, (text, sets))

    @settings(max_examples=FUZZ_EXAMPLES // BATCH, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.binary(min_size=BATCH * CASE_BYTES, max_size=BATCH * CASE_BYTES))
    def batch(blob: bytes) -> None:
        for i in range(BATCH):
            check(*case(blob[i * CASE_BYTES:(i + 1) * CASE_BYTES]))

    t0 = time.perf_counter()
    try:
        batch()
    finally:
        f.unlink(missing_ok=True)
    total = sum(counts.values())
    print(f"\nfuzz: {total} profiles in {time.perf_counter() - t0:.1f} s: "
          + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    assert total >= FUZZ_EXAMPLES
    assert counts["valid"] >= total // 100 and total - counts["valid"] >= total // 10, counts
    # a handful through the real CLI: exit 0 with nothing on stderr, or exit 2 with one line
    g = tmp_path / "case.yaml"
    for kind, (text, sets) in sorted(samples.items())[:8]:
        g.write_text(text, encoding="utf-8")
        res = cli(["profile", "validate", g, *[a for s in sets for a in ("--set", s)]], timeout=30)
        if kind == "valid":
            assert res.returncode == 0 and res.stderr == "", res.stderr
        else:
            _one_line(res, str(g))


@pytest.mark.parametrize(("args", "needle"), [
    (["up"], "error: rig up: the following arguments are required: profile"),
    (["replay", "x.mcap", "--speed", "abc"], "error: rig replay: argument --speed: invalid float value"),
    (["nosuch"], "error: rig: argument cmd: invalid choice: 'nosuch'"),
], ids=["missing_profile", "speed_not_a_number", "unknown_command"])
def test_usage_errors_are_one_line(cli, args: list[str], needle: str) -> None:
    """argparse's own errors print its usage block first; the rig's parser says what was wrong
    in one line and where the usage is (rig/cli.py `_Parser.error`), exit 2."""
    res = cli(args)
    line = _one_line(res)
    assert line.startswith(needle) and line.endswith("--help`)") and res.stdout == "", res


# -- the last bad inputs: refused before anything starts ----------------------------------
FIVE = ["recorder", "monitor", "sim", "fc", "companion"]


@pytest.mark.parametrize(("args", "needle"), [
    ([a for n in FIVE for a in ("--except", n)], "leaves no node to start on this host"),
    (["--set", "link.baud=12345"], "link.baud: 12345 is not a standard baud rate"),
    (["--set", "link.mode=mavlink", "--set", "link.transport=uart", "--set", "link.device=/nonexistent/tty"],
     "link.device /nonexistent/tty: No such file or directory"),
    (["--set", "link.mode=mavlink", "--set", "link.transport=uart", "--set", "link.device={file}"],
     "not a serial device (a regular file)"),
    (["--set", "link.mode=mavlink", "--set", "link.transport=uart", "--set", "link.device=/dev/null"],
     "link.device /dev/null: a character device but not a terminal"),
    (["--set", "link.mode=mavlink", "--set", "link.gcs_url=udpout:127.0.0.1:99999"],
     "link.gcs_url: port 99999"),
    (["--host-tag", "a/b"], "--host-tag 'a/b': expected 1-32 letters, digits or _"),
    (["--host-tag", "**"], "--host-tag '**'"),
    (["--connect", "tcp/127.0.0.1:1"], "--connect tcp/127.0.0.1:1: no router answers there"),
], ids=["except_all_five", "baud_12345", "device_missing", "device_regular_file", "device_dev_null",
        "gcs_port_99999", "host_tag_slash", "host_tag_wildcard", "connect_to_nobody"])
def test_up_last_bad_inputs_nothing_started(args: list[str], needle: str, tmp_path: Path,
                                            proc_reaper) -> None:
    """Real `rig up`: "nothing started" is the point (these used to start the five nodes and
    end in exit 3, or a traceback after 39 s for --except naming all five)."""
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = tmp_path / "out"
    res, nodes = _up(proc_reaper, [*[a.replace("{file}", str(afile)) for a in args], "--out", str(out)])
    line = _one_line(res, needle)
    assert ".rs" not in line, line  # no Rust source path
    assert not nodes and not out.exists(), (nodes, out)


def test_too_few_open_files_is_one_line(tmp_path: Path) -> None:
    """`ulimit -n 12`: one line naming the limit and the minimum, not a Rust panic (134)."""
    import resource

    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "rig.cli", "up", str(OK), "--out", str(out), "--quiet"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=60,
                         preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (12, 12)))
    _one_line(res, "open files limit 12 (ulimit -n): rig up needs at least 256")
    assert not out.exists()


@pytest.fixture
def read_only_dir(tmp_path: Path):
    """A read-only filesystem (a tmpfs mounted ro): refused even to root, as a user's
    read-only folder is to them. Unmounted at the end."""
    d = tmp_path / "ro"
    d.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "none", str(d)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a read-only tmpfs here (needs root): {res.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


@pytest.mark.parametrize("cmd", [
    ["recover", "{rec}", "-o", "{ro}/x.mcap"],
    ["identify", "{rec}", "-o", "{ro}/m.npz"],
    ["identify", "{rec}", "-o", "{ro}/m.npz", "--no-plot"],
    ["compare", "{run}", "{run}", "-o", "{ro}/cmp"],
    ["render", "{run}", "--out", "{ro}/scene.png"],
    ["sweep", str(REPO_ROOT / "profiles" / "sweep_q.yaml"), "--out", "{ro}/sw"],
], ids=["recover", "identify", "identify_no_plot", "compare", "render", "sweep"])
def test_output_to_read_only_folder_is_one_line(cmd: list[str], recording: Path, read_only_dir: Path) -> None:
    from conftest import run_cli_in_process

    argv = [a.replace("{rec}", str(recording)).replace("{run}", str(recording.parent))
            .replace("{ro}", str(read_only_dir)) for a in cmd]
    _one_line(run_cli_in_process(argv), str(read_only_dir), "is not writable")
    assert not any(read_only_dir.iterdir())


@pytest.mark.integration
def test_valid_host_tag_flies(tmp_path: Path, proc_reaper) -> None:
    """`--host-tag b` on one host: the monitor reports as monitor_b, and the watchdog knows it
    as the monitor by the key it publishes on (it used to wait for "monitor" and exit 3)."""
    out = tmp_path / "out"
    res, nodes = _up(proc_reaper, ["--host-tag", "b", "--set", "duration_s=3", "--out", str(out)])
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    assert "stalled" not in res.stderr and len({c.split("-m nodes.")[1].split()[0] for c in nodes}) == 5


def test_estimate_length_without_a_swing_is_one_line(recording: Path) -> None:
    """A recording whose payload does not swing (3 s of hover: the step comes at 5 s; any
    step_mpc run, whose swing the MPC damps): one line naming the run that would do."""
    from conftest import run_cli_in_process

    _one_line(run_cli_in_process(["estimate-length", recording.parent]),
              "the recording has no swing to read a length from", "profiles/length_probe.yaml")
