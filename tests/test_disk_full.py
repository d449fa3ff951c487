"""A full disk while flying: a real `rig up` into a small tmpfs (root: mount; unmounted in
teardown). The recorder's ENOSPC is exit 3 naming the recorder and the errno; the flight
stops cleanly (no survivors); the summary goes where it can be written (the run folder, else
the temporary folder), and the output says where; the `.part` stays and is recoverable
elsewhere with the command the message gives;
`rig recover` in place on the full disk is one line.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import REPO_ROOT, run_cli_in_process

SIZE = "1m"  # the run folder's logs and profile take ~40 KB; the recording ~150 KB/s


@pytest.fixture
def small_disk(tmp_path: Path):
    d = tmp_path / "disk"
    d.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={SIZE}", "none", str(d)],
                         capture_output=True, text=True, check=False)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {res.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)


@pytest.mark.integration
def test_disk_full_mid_flight(small_disk: Path, tmp_path: Path, proc_reaper) -> None:
    cmd = [sys.executable, "-m", "rig.cli", "up", str(REPO_ROOT / "profiles" / "step_pid.yaml"),
           "--set", "duration_s=30", "--out", str(small_disk), "--quiet"]
    tree = proc_reaper.popen(cmd, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = tree.root.communicate(timeout=90)
    code = tree.root.returncode
    assert code == 3, (code, out[-2000:], err[-2000:])
    assert "Traceback" not in out + err and "cannot create the run folder" not in err, err
    assert re.search(r"FAILED: node recorder failed on an I/O error: ENOSPC \(No space left on device\) "
                     r"at sim t=\d", err), err
    (run,) = small_disk.iterdir()
    part = run / "run.mcap.part"
    assert f"rig recover {part} -o OTHER" in err, err
    assert part.is_file() and not (run / "run.mcap").exists()
    # the summary: in the run folder if the few bytes it needs were still free, else in the
    # temporary folder; the output says which
    m = re.search(r"(?:summary|what is known): (\S+\.json)", out)
    assert m, out[-1500:]
    summary = Path(m.group(1))
    assert summary in (run / "summary.json", Path(tempfile.gettempdir()) / f"{run.name}.summary.json")
    s = json.loads(summary.read_text())
    if summary.parent != run:
        summary.unlink()
    assert s["launch"]["exit_code"] == 3 and s["launch"]["failed_node"] == "recorder"
    assert not tree.survivors(), tree.survivors()
    # in place on the full disk: one line; elsewhere: the flight up to the full disk
    res = run_cli_in_process(["recover", part])
    assert res.returncode == 2 and len(res.stderr.splitlines()) == 1, res.stderr
    assert "No space left on device" in res.stderr and "-o OTHER" in res.stderr, res.stderr
    other = tmp_path / "recovered.mcap"
    res = run_cli_in_process(["recover", part, "-o", other])
    assert res.returncode == 0, res.stderr
    n = int(re.search(r"recovered (\d+) messages", res.stdout).group(1))
    assert n > 1000, res.stdout
