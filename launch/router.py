"""``swarm router``: the Zenoh router every other process of a swarm connects to.

Its own module so that the launcher's router process (launch/child.py) imports no more than
typer, zenoh and the transport.
"""

from __future__ import annotations

from pathlib import Path

import typer

from swarm.cliutil import fail


def router(
    listen: list[str] = typer.Option(
        None, "--listen", help="Endpoint(s) to listen on, e.g. tcp/0.0.0.0:7447 "
        "(default: the --config file's, else tcp/127.0.0.1:7447)."
    ),
    config_file: str = typer.Option(
        None, "--config", help="Router JSON5 config (access control, auth, TLS), e.g. the "
        "router.json5 of `swarm secure init`."
    ),
) -> None:
    """Run the Zenoh router every other process of a swarm connects to."""
    import zenoh

    from swarm.process import stop_on_signals
    from swarm.transport import TransportError, run_router

    if config_file is not None and not Path(config_file).is_file():
        fail(f"--config: no such file {config_file!r}")
    if not listen and config_file is None:
        listen = ["tcp/127.0.0.1:7447"]
    zenoh.init_log_from_env_or("error")  # RUST_LOG=...access_control=debug shows denials
    stop = stop_on_signals()
    where = ", ".join(listen or []) or f"the endpoints of {config_file}"
    try:
        run_router(tuple(listen or ()), stop, config_file=config_file,
                   on_ready=lambda: typer.echo(f"zenoh router listening on {where}", err=True))
    except TransportError as exc:
        flag = "--listen" if listen else "--config"
        fail(f"{flag}: cannot start the router: {exc}")
