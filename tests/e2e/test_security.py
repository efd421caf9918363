"""Access control, authentication and TLS over a real Zenoh router on loopback.

The router runs under the configuration swarm/security.py generates; every session is a real
Zenoh client. Rogue puts are checked against legitimate ones sent after them, so a test fails
if the ACL lets a rogue frame through or blocks a legitimate one.
"""

from __future__ import annotations

import json
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from swarm import security
from swarm.config import ConfigError, TlsSettings, ZenohSettings
from swarm.keys import Keys
from swarm.transport import Bus, TransportError, free_port, loopback, run_router, zenoh_config
from tests.e2e.procs import wait_for
from tests.e2e.tlscerts import make_certs
from tests.paths import ROOT

RUN = "sec"
K = Keys(RUN)


class Router:
    def __init__(self, bundle: security.Bundle, endpoint: str) -> None:
        self.bundle, self.endpoint = bundle, endpoint
        self._stop = threading.Event()
        self._thread = threading.Thread(target=run_router, args=((endpoint,), self._stop),
                                        kwargs={"config_file": str(bundle.router)}, daemon=True)

    def __enter__(self) -> Router:
        self._thread.start()
        time.sleep(0.4)
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(5)

    def settings(self, **kw: object) -> ZenohSettings:
        return ZenohSettings(connect=(self.endpoint,), credentials=str(self.bundle.credentials),
                             **kw)  # type: ignore[arg-type]


@pytest.fixture()
def router(tmp_path: Path) -> Iterator[Router]:
    bundle = security.write_bundle(tmp_path / "zenoh", RUN, 2)
    with Router(bundle, loopback(free_port())) as r:
        yield r


class Inbox:
    """Raw frames a Bus receives on some keys."""

    def __init__(self, bus: Bus, *keys: str) -> None:
        self.frames: list[tuple[str, bytes]] = []
        for key in keys:
            bus.subscribe_raw(key, lambda k, d: self.frames.append((k, d)))

    def has(self, key: str, data: bytes) -> bool:
        return (key, data) in self.frames


# ------------------------------------------------------------------ the generated rules


def _ingress(acl: dict, user: str, message: str) -> list[zenoh.KeyExpr]:
    policy = next(p for p in acl["policies"] if p["subjects"] == [user])
    rules = [r for r in acl["rules"] if r["id"] in policy["rules"]]
    return [zenoh.KeyExpr(k) for r in rules if r["flows"] == ["ingress"] and message in
            r["messages"] for k in r["key_exprs"]]


def _may_put(acl: dict, user: str, key: str) -> bool:
    return any(ke.includes(zenoh.KeyExpr(key)) for ke in _ingress(acl, user, "put"))


def _may_subscribe(acl: dict, user: str, key: str) -> bool:
    return any(ke.includes(zenoh.KeyExpr(key))
               for ke in _ingress(acl, user, "declare_subscriber"))


def test_only_the_owner_may_publish_each_key() -> None:
    n = 4
    acl = security.access_control(security.grants(K, n, replay=True))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    users = security.identities(n, replay=True)
    assert {s["id"] for s in acl["subjects"]} == set(users)
    for i in range(n):
        me = security.agent_user(i)
        for key in (K.answer(i), K.status(i)):
            assert [u for u in users if _may_put(acl, u, key)] == [me], key
        for key in (K.rx(i), K.tick(i)):
            assert not _may_put(acl, me, key)
        assert [u for u in users if _may_put(acl, u, K.rx(i))] == ["netem", "replay"]
        assert [u for u in users if _may_put(acl, u, K.tick(i))] == ["world"]
        assert [u for u in users if _may_subscribe(acl, u, K.tick(i))] == [me]
        assert [u for u in users if _may_subscribe(acl, u, K.answer(i))] == ["world", "netem"]
    for key in (K.poses, K.clock, K.coverage, K.world_info):
        assert [u for u in users if _may_put(acl, u, key)] == ["world"]
    agents = [security.agent_user(i) for i in range(n)]
    assert [u for u in users if _may_subscribe(acl, u, K.world_info)] == agents
    assert [u for u in users if _may_put(acl, u, K.net_done)] == ["netem"]
    assert [u for u in users if _may_put(acl, u, K.stop)] == ["world", "launch"]
    # the live view: each owner alone publishes its stream, the viewer only listens
    owners = {K.view_world: "world", K.view_netem: "netem",
              **{K.view_uav(i): security.agent_user(i) for i in range(n)}}
    for key, owner in owners.items():
        assert [u for u in users if _may_put(acl, u, key)] == [owner], key
        assert [u for u in users if _may_subscribe(acl, u, key)] == ["view"], key
    assert not any(_may_put(acl, "view", key) for key in (*owners, K.stop, K.clock, K.answer(0)))
    assert not any(_may_subscribe(acl, "view", key)
                   for key in (K.clock, K.poses, K.tick(0), K.rx(0), K.answer(0), K.status(0)))


def test_bundle_files_are_private_and_consistent(tmp_path: Path) -> None:
    b = security.write_bundle(tmp_path / "z", RUN, 3)
    assert b.users == ["world", "netem", "agent-0", "agent-1", "agent-2", "launch", "view"]
    for path in [b.dictionary, *b.credentials.iterdir()]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    assert stat.S_IMODE(b.credentials.stat().st_mode) == 0o700
    lines = b.dictionary.read_text().splitlines()
    assert len({line.split(":")[1] for line in lines}) == 7  # one fresh password each
    for user in b.users:  # the directory form and the dictionary agree
        assert security.password_of(b.credentials, user) == security.password_of(b.dictionary,
                                                                                 user)
    cfg = json.loads(b.router.read_text())
    assert cfg["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(b.dictionary.resolve())
    assert cfg["scouting"]["gossip"]["enabled"] is False
    zenoh.Config.from_file(str(b.router))  # zenoh itself accepts every key


def test_bad_credential_settings_name_the_field(tmp_path: Path) -> None:
    b = security.write_bundle(tmp_path / "z", RUN, 1)
    ok = ZenohSettings(credentials=str(b.credentials))
    zenoh_config(ok, "agent-0")
    cases = [
        (ok, None, "zenoh.user"),
        (ok, "agent-7", "zenoh.credentials"),
        (ZenohSettings(credentials=str(tmp_path / "none.txt")), "world", "zenoh.credentials"),
        (ZenohSettings(tls=TlsSettings(root_ca=str(tmp_path / "ca.pem"))), None,
         "zenoh.tls.root_ca"),
        (ZenohSettings(tls=TlsSettings(certificate=str(b.dictionary))), None,
         "zenoh.tls.private_key"),
    ]
    for settings, identity, field in cases:
        with pytest.raises(ConfigError) as err:
            zenoh_config(settings, identity)
        assert err.value.field == field


# ------------------------------------------------------------------ a real router


def test_rogue_puts_are_dropped_and_legitimate_ones_delivered(router: Router) -> None:
    s = router.settings()
    world, netem = Bus(s, K, "world"), Bus(s, K, "netem")
    a0, a1 = Bus(s, K, "agent-0"), Bus(s, K, "agent-1")
    buses = [world, netem, a0, a1]
    try:
        at_a1 = Inbox(a1, K.rx(1), K.tick(1))
        at_world = Inbox(world, K.answer("*"))
        time.sleep(0.3)
        # agent-0 (authenticated, but not the owner) forges agent-1's inputs and command
        for key in (K.rx(1), K.tick(1), K.answer(1)):
            a0.publish_raw(key, b"rogue")
        netem.publish_raw(K.rx(1), b"netem")
        world.publish_raw(K.tick(1), b"world")
        a1.publish_raw(K.answer(1), b"agent-1")
        assert wait_for(lambda: at_a1.has(K.rx(1), b"netem") and at_a1.has(K.tick(1), b"world")
                        and at_world.has(K.answer(1), b"agent-1"))
        time.sleep(0.3)  # the rogue frames went first; give them every chance to arrive
        assert not any(d == b"rogue" for _k, d in at_a1.frames + at_world.frames)
        # and agent-0 may not even subscribe to another UAV's inputs
        spy = Inbox(a0, K.rx(1), K.tick("*"))
        time.sleep(0.3)
        netem.publish_raw(K.rx(1), b"netem-2")
        world.publish_raw(K.tick(1), b"world-2")
        assert wait_for(lambda: at_a1.has(K.rx(1), b"netem-2")
                        and at_a1.has(K.tick(1), b"world-2"))
        time.sleep(0.2)
        assert spy.frames == []
    finally:
        for b in buses:
            b.close()


def test_unknown_users_and_wrong_passwords_cannot_connect(router: Router, tmp_path: Path) -> None:
    forged = tmp_path / "forged.txt"
    forged.write_text("netem:not-the-password\nmallory:whatever\n")
    for settings, identity in ((ZenohSettings(connect=(router.endpoint,)), None),
                               (ZenohSettings(connect=(router.endpoint,),
                                              credentials=str(forged)), "netem"),
                               (ZenohSettings(connect=(router.endpoint,),
                                              credentials=str(forged)), "mallory")):
        with pytest.raises(TransportError):
            Bus(settings, K, identity)
    Bus(router.settings(), K, "netem").close()  # while the real password gets in


def test_liveliness_flows_through_the_acl(router: Router) -> None:
    s = router.settings()
    world, a0 = Bus(s, K, "world"), Bus(s, K, "agent-0")
    seen: list[tuple[str, str, bool]] = []
    try:
        a0.announce("agent", 0)
        time.sleep(0.2)
        world.watch_alive(lambda r, i, up: seen.append((r, i, up)))  # history: a0 is there
        assert wait_for(lambda: ("agent", "0", True) in seen)
        a0.close()
        assert wait_for(lambda: ("agent", "0", False) in seen)
    finally:
        world.close()
        a0.close()


# ------------------------------------------------------------------ TLS


def _tls_router(tmp: Path, certs: dict[str, Path], *, mtls: bool) -> Router:
    tls = security.RouterTls(str(certs["router"]), str(certs["router-key"]),
                             str(certs["ca"]) if mtls else "", mtls)
    bundle = security.write_bundle(tmp / "zenoh", RUN, 1, tls=tls)
    return Router(bundle, f"tls/127.0.0.1:{free_port()}")


def _exchange(r: Router, tls: TlsSettings) -> None:
    world, a0 = Bus(r.settings(tls=tls), K, "world"), Bus(r.settings(tls=tls), K, "agent-0")
    try:
        inbox = Inbox(a0, K.tick(0))
        time.sleep(0.3)
        world.publish_raw(K.tick(0), b"over tls")
        assert wait_for(lambda: inbox.has(K.tick(0), b"over tls"))
    finally:
        world.close()
        a0.close()


def test_tls_with_a_self_signed_ca(tmp_path: Path) -> None:
    certs = make_certs(tmp_path, "127.0.0.1")
    with _tls_router(tmp_path, certs, mtls=False) as r:
        _exchange(r, TlsSettings(root_ca=str(certs["ca"])))
        for tls in (TlsSettings(), TlsSettings(root_ca=str(certs["other-ca"]))):
            with pytest.raises(TransportError):  # the router's certificate is not trusted
                Bus(r.settings(tls=tls), K, "world")


def test_mutual_tls_requires_a_client_certificate(tmp_path: Path) -> None:
    certs = make_certs(tmp_path, "127.0.0.1")
    with _tls_router(tmp_path, certs, mtls=True) as r:
        _exchange(r, TlsSettings(root_ca=str(certs["ca"]), certificate=str(certs["client"]),
                                 private_key=str(certs["client-key"])))
        with pytest.raises(TransportError):
            Bus(r.settings(tls=TlsSettings(root_ca=str(certs["ca"]))), K, "world")


# ------------------------------------------------------------------ the command


def _swarm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "launch.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def test_secure_init_writes_the_bundle_and_rejects_bad_flags(tmp_path: Path) -> None:
    out = tmp_path / "secure"
    proc = _swarm("secure", "init", "--agents", "3", "--run", "demo", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (out / "credentials").iterdir()) == [
        "agent-0.txt", "agent-1.txt", "agent-2.txt", "launch.txt", "netem.txt", "view.txt",
        "world.txt"]
    cfg = json.loads((out / "router.json5").read_text())
    assert cfg["listen"]["endpoints"] == ["tcp/0.0.0.0:7447"]
    assert "swarm/demo/uav/2/answer" in json.dumps(cfg["access_control"])
    for args, field in ((["--run", "bad id"], "--run"),
                        (["--listen", "tls/0.0.0.0:7447"], "--listen"),
                        (["--tls-cert", str(out / "router.json5")], "--tls-key"),
                        (["--mtls"], "--mtls"),
                        (["--tls-ca", str(tmp_path / "missing.pem")], "--tls-ca")):
        base = {"--agents": "2", "--run": "demo", "--out": str(tmp_path / "x")}
        flags = [a for kv in base.items() for a in kv if kv[0] not in args] + args
        bad = _swarm("secure", "init", *flags)
        assert bad.returncode != 0 and f"error: {field}:" in bad.stderr, bad.stderr
