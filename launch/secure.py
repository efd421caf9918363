"""``swarm secure init``: the router's access control and every process's credentials, for a
swarm started by hand across hosts (``swarm launch`` makes the same in its run directory)."""

from __future__ import annotations

from pathlib import Path

import typer

from swarm.cliutil import fail

secure_app = typer.Typer(no_args_is_help=True,
                         help="Access control, passwords and TLS for a multi-host swarm.")


def _existing(flag: str, path: str | None) -> str:
    if path is None:
        return ""
    if not Path(path).is_file():
        fail(f"{flag}: no such file {path!r}")
    return str(Path(path).resolve())


@secure_app.command("init")
def init(
    agents: int = typer.Option(..., "--agents", "-n", help="Number of agents (run.agents)."),
    run: str = typer.Option(..., "--run", help="Run id every process will use (run.id)."),
    out: Path = typer.Option(..., "--out", help="Directory to write (made 0700)."),
    listen: list[str] = typer.Option(
        ["tcp/0.0.0.0:7447"], "--listen", help="Router endpoint(s), e.g. tls/0.0.0.0:7447."),
    tls_cert: str = typer.Option(None, "--tls-cert", help="Router certificate (PEM)."),
    tls_key: str = typer.Option(None, "--tls-key", help="Router private key (PEM)."),
    tls_ca: str = typer.Option(None, "--tls-ca", help="CA of the client certificates."),
    mtls: bool = typer.Option(False, "--mtls", help="Require a client certificate too."),
    replay: bool = typer.Option(False, "--replay",
                                help="Also a user for `swarm netem replay` (publishes net/rx)."),
) -> None:
    """Write DIR/router.json5 (ACL, auth, TLS), DIR/passwords.txt, DIR/credentials/<user>.txt."""
    from swarm import security
    from swarm.keys import check_run_id

    try:
        check_run_id(run)
    except ValueError as exc:
        fail(f"--run: {exc}")
    if not 1 <= agents <= 64:
        fail(f"--agents: {agents} is not in 1..64")
    cert, key, ca = (_existing("--tls-cert", tls_cert), _existing("--tls-key", tls_key),
                     _existing("--tls-ca", tls_ca))
    if bool(cert) != bool(key):
        fail("--tls-key: --tls-cert and --tls-key go together")
    if mtls and not (cert and ca):
        fail("--mtls: needs --tls-cert, --tls-key and --tls-ca (the clients' CA)")
    if any(ep.startswith("tls/") for ep in listen) and not cert:
        fail("--listen: a tls/ endpoint needs --tls-cert and --tls-key")
    tls = security.RouterTls(cert, key, ca, mtls) if cert else None
    bundle = security.write_bundle(out, run, agents, listen=tuple(listen), tls=tls,
                                   replay=replay)
    typer.echo(f"wrote {bundle.router}, {bundle.dictionary} and "
               f"{len(bundle.users)} files in {bundle.credentials}/", err=True)
    typer.echo(f"router:  swarm router --config {bundle.router}", err=True)
    typer.echo("every other process: in the scenario TOML,\n"
               f'  [zenoh]\n  credentials = "{bundle.credentials}"', err=True)


def register(app: typer.Typer) -> None:
    app.add_typer(secure_app, name="secure")
