"""Security: loopback by default, remote only when asked, mutual TLS, access control.

- `rig up --listen tcp/0.0.0.0:X` is the only way to listen beyond loopback: the same
  endpoint from a profile without the flag is refused before anything starts;
- mutual TLS (certificates made here with `cryptography`): a client with a certificate
  from the rig's CA connects and exchanges messages; one without a certificate, or with a
  certificate from another CA, cannot;
- access control at the router: the companion (certificate CN "companion") may publish
  fc/setpoint and companion/*, and a publish of sim/state or fc/actuators from it is refused.
(tests/test_rig_up.py::test_loopback_only checks the sockets of a default run.)
"""

from __future__ import annotations

import datetime
import ipaddress
import time
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from rig.access import PUBLISHES, RunSecrets, router_security
from rig.bus import (
    Bus,
    companion_acl,
    free_port,
    make_config,
    open_router,
    tls_config,
    wait_for,
    write_zenoh_config,
)
from rig.errors import RigError
from rig.messages import ActuatorMotors, Heartbeat, SimState, TrajectorySetpoint
from rig.seqgate import ChannelOwner, SeqGate


# -- certificates -----------------------------------------------------------------------------
def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write(path: Path, cert: x509.Certificate, key) -> tuple[Path, Path]:
    c, k = path.with_suffix(".crt"), path.with_suffix(".key")
    c.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    k.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption()))
    return c, k


def _ca(cn: str):
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(_name(cn))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False,
                                         data_encipherment=False, key_agreement=False,
                                         encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    return cert, key


def _leaf(cn: str, ca_cert, ca_key):
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                        x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(ca_key, hashes.SHA256()))
    return cert, key


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> dict[str, tuple[Path, Path, Path]]:
    """name -> (ca.crt, cert, key) for: router ("desktop"), companion, fc, and a rogue
    companion whose certificate is signed by another CA."""
    d = tmp_path_factory.mktemp("pki")
    ca_cert, ca_key = _ca("hitl-rig test CA")
    ca_path, _ = _write(d / "ca", ca_cert, ca_key)
    out = {}
    for cn in ("desktop", "companion", "fc"):
        c, k = _write(d / cn, *_leaf(cn, ca_cert, ca_key))
        out[cn] = (ca_path, c, k)
    rogue_ca, rogue_key = _ca("rogue CA")
    c, k = _write(d / "rogue", *_leaf("companion", rogue_ca, rogue_key))
    out["rogue"] = (ca_path, c, k)
    return out


def _cfg(tmp: Path, name: str, pki, *extra) -> str:
    ca, c, k = pki[name]
    return str(write_zenoh_config(tmp / f"{name}.json5", tls_config(ca, c, k), *extra))


# -- loopback by default ----------------------------------------------------------------------
def test_non_loopback_listen_needs_the_flag(cli, tmp_path: Path) -> None:
    port = free_port()
    r = cli(["up", "profiles/step_pid.yaml", "--set", f"zenoh.listen=[tcp/0.0.0.0:{port}]",
             "--out", tmp_path, "--quiet"], timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "not loopback" in r.stderr and "--listen" in r.stderr and "Traceback" not in r.stderr
    assert not any(tmp_path.iterdir()), "nothing may be created before the check"
    with pytest.raises(RigError, match="not loopback"):
        make_config("router", listen=[f"tcp/0.0.0.0:{port}"])
    with pytest.raises(RigError, match="not loopback"):
        make_config("client", connect=["tcp/10.200.0.1:7447"])
    make_config("router", listen=[f"tcp/0.0.0.0:{port}"], allow_remote=True)  # the flag allows it


# -- mutual TLS -------------------------------------------------------------------------------
def test_mutual_tls(tmp_path: Path, pki) -> None:
    ep = f"tls/localhost:{free_port()}"
    with open_router("sec", [ep], config_file=_cfg(tmp_path, "desktop", pki)) as router:
        got = router.subscribe("fc/setpoint", TrajectorySetpoint)
        with Bus("sec", "companion", connect=[ep], config_file=_cfg(tmp_path, "companion", pki)) as comp:
            pub = comp.publisher("fc/setpoint", TrajectorySetpoint, control=True)
            assert wait_for(lambda: (pub.put(TrajectorySetpoint(velocity=[1.0, None, None])),
                                     got.wait(0.2))[1] is not None, 10.0), "mTLS client got nothing through"
    # a client without a certificate / with a certificate from another CA cannot connect
    with open_router("sec", [ep], config_file=_cfg(tmp_path, "desktop", pki)):
        for who in ("none", "rogue"):
            if who == "none":
                ca = pki["desktop"][0]
                cfg = write_zenoh_config(tmp_path / "nocert.json5", {"transport": {"link": {"tls": {
                    "root_ca_certificate": str(ca), "enable_mtls": True}}}})
            else:
                cfg = _cfg(tmp_path, "rogue", pki)
            conf = make_config("client", connect=[ep], config_file=str(cfg))
            conf.insert_json5("connect/timeout_ms", "2000")
            import zenoh

            t0 = time.monotonic()
            with pytest.raises(zenoh.ZError):
                zenoh.open(conf).close()
            assert time.monotonic() - t0 < 15


# -- access control ---------------------------------------------------------------------------
def test_acl_companion_may_publish_only_its_keys(tmp_path: Path, pki) -> None:
    ep = f"tls/localhost:{free_port()}"
    router_cfg = _cfg(tmp_path, "desktop", pki, companion_acl())
    with open_router("acl", [ep], config_file=router_cfg), \
            Bus("acl", "fc", connect=[ep], config_file=_cfg(tmp_path, "fc", pki)) as fc, \
            Bus("acl", "companion", connect=[ep], config_file=_cfg(tmp_path, "companion", pki)) as comp:
        sp_in = fc.subscribe("fc/setpoint", TrajectorySetpoint)
        state_in = fc.subscribe("sim/state", SimState)
        raw_in = fc.subscribe_raw("**")
        sp = comp.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        forged = comp.publisher("sim/state", SimState, control=True)
        state = SimState(position=[0, 0, -2], velocity=[0, 0, 0], acceleration=[0, 0, 0],
                         q=[1, 0, 0, 0], angular_velocity=[0, 0, 0], motor_thrust=[1, 1, 1, 1])
        time.sleep(0.5)
        ok = wait_for(lambda: (sp.put(TrajectorySetpoint(velocity=[1.0, None, None])),
                               sp_in.wait(0.2))[1] is not None, 10.0)
        assert ok, "the companion's allowed publish (fc/setpoint) did not arrive"
        for _ in range(20):
            forged.put(state)
            comp.put_raw("fc/actuators", b'{"control": [1, 1, 1, 1], "state_seq": 1}')
            comp.put_raw("companion/stats", b"{}")  # allowed key (content aside)
            time.sleep(0.02)
        time.sleep(0.5)
        assert state_in.wait(0.5) is None, "a forbidden publish (sim/state) got through"
        keys = set()
        while not raw_in.empty():
            keys.add(raw_in.get_nowait().key)
        assert "rig/acl/fc/actuators" not in keys and "rig/acl/sim/state" not in keys, keys
        assert "rig/acl/companion/stats" in keys, keys
        # the fc itself (another subject) may publish sim/state-like keys
        fc_pub = fc.publisher("sim/state", SimState, control=True)
        probe = comp.subscribe("sim/state", SimState)
        assert wait_for(lambda: (fc_pub.put(state), probe.wait(0.2))[1] is not None, 10.0)


# -- every run: per-run credentials and the table's access control (rig/access.py) -----------


@pytest.fixture
def secure_router(tmp_path: Path):
    secrets = RunSecrets.create(tmp_path / "secrets")
    ep = f"tcp/127.0.0.1:{free_port()}"
    with open_router("run", [ep], security=router_security("run", secrets)) as router:
        yield ep, secrets, router


def _as(role: str, ep: str, secrets: RunSecrets) -> Bus:
    return Bus("run", role, connect=[ep], credentials=str(secrets.node_file(role)))


def test_secrets_are_private_and_differ_per_run(tmp_path: Path) -> None:
    a = RunSecrets.create(tmp_path / "a")
    b = RunSecrets.create(tmp_path / "b")
    assert (a.folder.stat().st_mode & 0o777) == 0o700
    for p in a.folder.iterdir():
        assert (p.stat().st_mode & 0o777) == 0o600, p
    assert set(a.passwords) == set(PUBLISHES) and not set(a.passwords.values()) & set(b.passwords.values())
    again = RunSecrets.load(a.folder)  # RIG_SECRETS: made beforehand, shared by the hosts
    assert again.passwords == a.passwords and again.zids == a.zids and again.recorder_zid
    a.folder.chmod(0o755)
    with pytest.raises(RigError, match="must be 0700"):
        RunSecrets.load(a.folder)
    with pytest.raises(RigError, match="not a credentials folder"):
        RunSecrets.load(tmp_path)
    a.remove()
    assert not a.folder.exists()


def test_foreign_client_refused(secure_router, tmp_path: Path) -> None:
    """A plain zenoh client without the run's credentials, or with a wrong password, cannot
    open a session on the run's router; with its role's file it can."""
    import json as _json

    import zenoh

    ep, secrets, _ = secure_router
    wrong = tmp_path / "wrong.json"
    wrong.write_text(_json.dumps({"transport": {"auth": {"usrpwd": {"user": "companion",
                                                                     "password": "guess"}}}}))
    for creds in (None, wrong):
        conf = make_config("client", connect=[ep], credentials=str(creds) if creds else "")
        conf.insert_json5("connect/timeout_ms", "1500")
        with pytest.raises(zenoh.ZError):
            zenoh.open(conf).close()
    with _as("companion", ep, secrets):
        pass


def test_table_acl_each_role_publishes_only_its_keys(secure_router) -> None:
    """From PUBLISHES: the companion's fc/setpoint arrives, the same put from the monitor (an
    authenticated node of another role) and fc/actuators from the companion are refused."""
    ep, secrets, _ = secure_router
    with _as("fc", ep, secrets) as fc, _as("companion", ep, secrets) as comp, \
            _as("monitor", ep, secrets) as mon, _as("sim", ep, secrets) as sim:
        sp_in = sim.subscribe("fc/setpoint", TrajectorySetpoint, maxsize=1000)
        act_in = sim.subscribe("fc/actuators", ActuatorMotors, maxsize=1000)
        hb_in = sim.subscribe("monitor/heartbeat", Heartbeat, maxsize=1000)
        good = comp.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        assert wait_for(lambda: (good.put(TrajectorySetpoint(velocity=[1.0, None, None])),
                                 sp_in.wait(0.2))[1] is not None, 10.0)
        forged_sp = mon.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        forged_act = comp.publisher("fc/actuators", ActuatorMotors, control=True)
        mon_hb = mon.publisher("monitor/heartbeat", Heartbeat)
        fc_act = fc.publisher("fc/actuators", ActuatorMotors, control=True)
        time.sleep(0.3)
        sp_in.drain()
        for _ in range(20):
            forged_sp.put(TrajectorySetpoint(velocity=[None, None, 3.0]))
            forged_act.put(ActuatorMotors(control=[1.0, 1.0, 1.0, 1.0]))
            mon_hb.put(Heartbeat(node="monitor", counter=0, pid=1, host="h"))
            fc_act.put(ActuatorMotors(control=[0.5, 0.5, 0.5, 0.5]))
            time.sleep(0.01)
        assert wait_for(lambda: len(hb_in.drain()) > 0, 5.0), "the monitor's own key did not arrive"
        time.sleep(0.3)
        assert sp_in.drain() == [], "a setpoint from the monitor got through"
        acts = act_in.drain()
        assert acts and all(a.control == [0.5] * 4 for a in acts), "the companion's fc/actuators got through"


def test_forged_seq_does_not_silence_the_genuine_publisher(secure_router) -> None:
    """Two publishers on fc/setpoint (the genuine companion and one holding the companion's
    credentials): 5 forged setpoints with seq + 999,000, after which every genuine setpoint
    is still accepted (the gates are per publisher); nothing dropped as stale."""
    ep, secrets, _ = secure_router
    with _as("fc", ep, secrets) as fc, _as("companion", ep, secrets) as comp, \
            _as("companion", ep, secrets) as thief:
        sub = fc.subscribe("fc/setpoint", TrajectorySetpoint, maxsize=10000)
        genuine = comp.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        assert wait_for(lambda: (genuine.put(TrajectorySetpoint(velocity=[1.0, None, None])),
                                 sub.wait(0.2))[1] is not None, 10.0)
        forged = thief.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        time.sleep(0.3)
        sub.drain()
        for _ in range(10):
            genuine.put(TrajectorySetpoint(velocity=[1.0, None, None]))
        forged.seq = genuine.seq + 999_000
        for _ in range(5):
            forged.put(TrajectorySetpoint(velocity=[None, None, 3.0]))
        time.sleep(0.1)
        for _ in range(200):
            genuine.put(TrajectorySetpoint(velocity=[1.0, None, None]))
            time.sleep(0.001)
        got: list[TrajectorySetpoint] = []
        assert wait_for(lambda: (got.extend(sub.drain()), len(got) >= 215)[1], 10.0), len(got)
        assert sum(1 for m in got if m.velocity[0] == 1.0) == 210
        assert sub.reasons == {}, sub.reasons


def test_seq_gate_per_publisher() -> None:
    """The one gate (bus subscriptions and the recorder): per (key, source)."""
    g = SeqGate()
    ms = 1_000_000
    t = 1_000_000 * ms
    assert g.check("k", 0, t, "a") == ""
    assert g.check("k", 1, t + 4 * ms, "a") == ""
    assert g.check("k", 999_001, t + 5 * ms, "b") == ""        # a second publisher: its own stream
    assert g.check("k", 2, t + 8 * ms, "a") == ""              # the genuine one is not silenced
    assert g.check("k", 2, t + 8 * ms, "a") == "stale_seq"     # a duplicate
    assert g.check("k", 3 + 1_000_001, t + 9 * ms, "a") == "seq_implausible"
    assert g.check("k", 0, t + 10 * ms, "a") == ""             # a restart: seq 0, newer sent_ns
    # a replay under a new publisher id cannot start a stream; a known publisher's stream is
    # judged by its seq alone (stamped 300 ms older is what a wall-clock step back looks like)
    assert g.check("k", 1, t + 4 * ms - 300 * ms, "c") == "stale_seq"
    assert g.check("k", 5, t + 11 * ms, "d") == ""
    assert g.check("k", 6, t - 300 * ms, "d") == ""
    assert g.check("k", 7, t - 299 * ms, "d") == ""
    # no source id (put_raw): the key's highest seq must move forward
    assert g.check("k", 2, t + 12 * ms, "") == "stale_seq"
    assert g.check("k", 999_002, t + 12 * ms, "") == ""
    assert g.check("k", 3, t + 13 * ms, "a") == ""             # ...and changes nothing for "a"
    assert g.check("j", 100_000_001, t, "a") == "seq_implausible"
    assert g.check("j", -1, t, "a") == "seq_implausible"


def test_channel_owner_keeps_one_publisher_per_recorded_channel() -> None:
    o = ChannelOwner()
    ms = 1_000_000
    assert o.owns("k", "a", 0) and o.owns("k", "a", 20 * ms)
    assert not o.owns("k", "b", 30 * ms)                       # a second live publisher
    assert o.owns("k", "a", 40 * ms)
    assert not o.owns("k", "b", 40 * ms + 499 * ms)            # the owner silent < 0.5 s
    assert o.owns("k", "b", 40 * ms + 501 * ms)                # ... > 0.5 s: a restarted node
    assert o.owns("h", "a", 0) and o.owns("h", "a", 1000 * ms)  # a 1 Hz topic
    assert not o.owns("h", "b", 2500 * ms)                     # < 3 of its intervals
    assert o.owns("h", "b", 4100 * ms)
