"""Zenoh access control for a run: who may publish, subscribe and announce what.

Pure generation (no process is started here): from a run id and the number of agents, the
router's ``access_control`` section (default deny), the ``transport/auth/usrpwd`` dictionary
with one random password per process instance, and optional TLS settings. Measured with
zenoh 1.10 (tests/e2e/test_security.py): a publisher needs ``put`` on ingress and, to learn of
its subscribers, ``declare_subscriber`` on egress for their key expressions; a subscriber
``declare_subscriber`` on ingress and ``put`` on egress; a liveliness token holder
``liveliness_token`` on ingress, a liveliness watcher ``declare_liveliness_subscriber`` on
ingress and ``liveliness_token`` on egress. A denied put is dropped silently (the sender's
``put()`` succeeds). Peers bypass a router's ACL through gossip, so every process is a client
and the router gossips nothing.

The key lists below mirror what each process really does (bus.publish / bus.subscribe /
announce / watch_alive in worldsim/server.py, netem/broker.py, agent/node.py, launch/run.py,
netem/cli.py): a process that starts using a new key must get it here too, or its messages
are dropped.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from swarm.keys import Keys

ROUTER_FILE = "router.json5"
DICTIONARY_FILE = "passwords.txt"
CREDENTIALS_DIR = "credentials"


@dataclass(frozen=True)
class Grant:
    """What one process instance may do on the bus, as key expressions."""

    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    """Liveliness tokens it may declare."""
    watch: tuple[str, ...] = ()
    """Liveliness key expressions it may subscribe to (with history)."""


def agent_user(uav: int) -> str:
    return f"agent-{uav}"


def identities(agents: int, *, replay: bool = False) -> list[str]:
    """One Zenoh user per process instance of a run."""
    names = ["world", "netem", *(agent_user(i) for i in range(agents)), "launch", "view"]
    return names + (["replay"] if replay else [])


def grants(keys: Keys, agents: int, *, replay: bool = False) -> dict[str, Grant]:
    """Every key each process of the run publishes, subscribes to or announces on."""
    k = keys
    out = {
        # The world reads the agents' Answers whole (one message a tick for it and netem);
        # it uses their commands only, the packets are netem's.
        "world": Grant(
            publish=(k.poses, k.tick("*"), k.coverage, k.clock, k.world_info, k.stop,
                     k.view_world),
            subscribe=(k.answer("*"), k.net_done, k.stop),
            tokens=(k.alive("world", 0),), watch=(k.alive_all(),)),
        "netem": Grant(
            publish=(k.rx("*"), k.net_done, k.view_netem),
            subscribe=(k.clock, k.poses, k.answer("*"), k.stop),
            tokens=(k.alive("netem", 0),), watch=(k.alive_all(),)),
        # The launcher only watches progress and may end the run.
        "launch": Grant(publish=(k.stop,), subscribe=(k.coverage, k.poses, k.stop)),
        # `swarm view` only listens: the owners' visual streams, and the end of the run. Any
        # number of viewers may stand (one token each), so its instance is free.
        "view": Grant(subscribe=(*k.view_streams(), k.stop), tokens=(k.alive("view", "*"),),
                      watch=(k.alive_all(),)),
    }
    for i in range(agents):
        # Its own tick (pose and scan) only: what it learns of the others comes through netem.
        out[agent_user(i)] = Grant(
            publish=(k.answer(i), k.status(i), k.view_uav(i)),
            subscribe=(k.tick(i), k.world_info, k.rx(i), k.stop),
            tokens=(k.alive("agent", i),), watch=(k.alive_all(),))
    if replay:  # `swarm netem replay` stands in for netem: it publishes deliveries only
        out["replay"] = Grant(publish=(k.rx("*"),), tokens=(k.alive("replay", 0),))
    return out


def _rule(rule_id: str, flow: str, messages: list[str], key_exprs: tuple[str, ...]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": messages,
            "key_exprs": list(key_exprs)}


def _matching(publish: tuple[str, ...], subscriptions: set[str]) -> tuple[str, ...]:
    """Subscription key expressions that would receive some of ``publish``."""
    pubs = [zenoh.KeyExpr(p) for p in publish]
    return tuple(sorted(s for s in subscriptions
                        if any(zenoh.KeyExpr(s).intersects(p) for p in pubs)))


def _rules_of(user: str, g: Grant, subscriptions: set[str]) -> list[dict]:
    rules = []
    if g.publish:
        rules.append(_rule(f"{user}/publish", "ingress", ["put"], g.publish))
        # A client publisher sends only where the router has told it of a subscriber (write
        # side filtering), so it must hear the matching subscriptions: metadata, no data.
        heard = _matching(g.publish, subscriptions)
        if heard:
            rules.append(_rule(f"{user}/find-subscribers", "egress", ["declare_subscriber"],
                               heard))
    if g.subscribe:
        rules.append(_rule(f"{user}/subscribe", "ingress", ["declare_subscriber"], g.subscribe))
        rules.append(_rule(f"{user}/receive", "egress", ["put"], g.subscribe))
    if g.tokens:
        rules.append(_rule(f"{user}/announce", "ingress", ["liveliness_token"], g.tokens))
    if g.watch:
        rules.append(_rule(f"{user}/watch", "ingress", ["declare_liveliness_subscriber"],
                           g.watch))
        rules.append(_rule(f"{user}/watch-receive", "egress", ["liveliness_token"], g.watch))
    return rules


def access_control(granted: dict[str, Grant]) -> dict:
    """The router's ``access_control`` section: default deny, one subject per user name."""
    rules, subjects, policies = [], [], []
    subscriptions = {key for g in granted.values() for key in g.subscribe}
    for user, g in granted.items():
        mine = _rules_of(user, g, subscriptions)
        rules += mine
        subjects.append({"id": user, "usernames": [user]})
        if mine:
            policies.append({"id": user, "rules": [r["id"] for r in mine], "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def new_passwords(users: list[str]) -> dict[str, str]:
    return {u: secrets.token_urlsafe(24) for u in users}


def dictionary(passwords: dict[str, str]) -> str:
    """The ``user:password`` lines of zenoh's ``usrpwd.dictionary_file``."""
    return "".join(f"{u}:{p}\n" for u, p in passwords.items())


@dataclass(frozen=True)
class RouterTls:
    """The router's TLS files; ``mtls`` also requires each client's certificate."""

    certificate: str
    private_key: str
    root_ca: str = ""
    """CA that signs client certificates (needed with ``mtls``)."""
    mtls: bool = False


def router_config(acl: dict | None, listen: tuple[str, ...] = (), *,
                  dictionary_file: str | None = None, tls: RouterTls | None = None) -> dict:
    """A whole router configuration (mode, endpoints, auth, TLS, ACL) as one JSON5 object."""
    cfg: dict = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        # Peers would reach each other directly on gossip, around the ACL: none is told.
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    transport: dict = {}
    if dictionary_file is not None:
        transport["auth"] = {"usrpwd": {"dictionary_file": dictionary_file}}
    if tls is not None:
        link: dict[str, str | bool] = {"listen_certificate": tls.certificate,
                                       "listen_private_key": tls.private_key}
        if tls.root_ca:
            link["root_ca_certificate"] = tls.root_ca
        if tls.mtls:
            link["enable_mtls"] = True
        transport["link"] = {"tls": link}
    if transport:
        cfg["transport"] = transport
    if acl is not None:
        cfg["access_control"] = acl
    return cfg


@dataclass(frozen=True)
class Bundle:
    """What ``write_bundle`` wrote: the router's config and every process's credentials."""

    directory: Path
    router: Path
    dictionary: Path
    credentials: Path
    """Directory of ``<user>.txt`` files, one ``user:password`` line each."""
    users: list[str] = field(default_factory=list)


def _write_private(path: Path, text: str) -> None:
    """Create ``path`` readable by its owner only, before any secret is in it."""
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def write_bundle(out: Path, run: str, agents: int, *, listen: tuple[str, ...] = (),
                 tls: RouterTls | None = None, replay: bool = False) -> Bundle:
    """Write the router config, the password dictionary and per-process credential files."""
    out.mkdir(parents=True, exist_ok=True)
    creds = out / CREDENTIALS_DIR
    creds.mkdir(exist_ok=True)
    os.chmod(out, 0o700)
    os.chmod(creds, 0o700)
    users = identities(agents, replay=replay)
    passwords = new_passwords(users)
    dict_path = out / DICTIONARY_FILE
    _write_private(dict_path, dictionary(passwords))
    for user, password in passwords.items():
        _write_private(creds / f"{user}.txt", f"{user}:{password}\n")
    acl = access_control(grants(Keys(run), agents, replay=replay))
    router = out / ROUTER_FILE
    cfg = router_config(acl, listen, dictionary_file=str(dict_path.resolve()), tls=tls)
    router.write_text(json.dumps(cfg, indent=2) + "\n")
    return Bundle(out, router, dict_path, creds, users)


class CredentialError(ValueError):
    pass


def password_of(credentials: Path, user: str) -> str:
    """``user``'s password from a ``user:password`` file, or from ``<dir>/<user>.txt``."""
    path = credentials / f"{user}.txt" if credentials.is_dir() else credentials
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise CredentialError(f"cannot read {path}: {exc.strerror}") from None
    for line in lines:
        name, sep, password = line.partition(":")
        if sep and name == user:
            return password
    raise CredentialError(f"no password for user {user!r} in {path}")
