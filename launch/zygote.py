"""Start a run's children by forking one warm template process instead of fresh interpreters.

Each of netem, the agents and the world spends about a second of CPU before its first tick on
the same work: importing numpy, scipy, numba, zenoh and pybullet and loading the compiled
kernels from numba's cache. On two cores, four of them at once are most of a run's start-up.
The template (``python -m launch.zygote LOG``, started by the launcher) does it once, then
forks each child on request. The child is the launcher's own: it forks through an intermediate
that exits at once, so the kernel re-parents it to the launcher (a child subreaper), which
waits for it like any child. ps shows it with the command line it would have had
(setproctitle), it gets SIGTERM when the launcher dies (PR_SET_PDEATHSIG, as every child), and
it exits as the interpreter would (threads joined, atexit handlers run, output flushed) but
without tearing down its objects: that teardown writes to every page the child shares with the
template (reference counts) and cost each child ~0.4 s of CPU, over 2 s per run.

A grid runs hundreds of launches, and each would pay for its own template again, and for its
launcher's imports. ``python -m launch.zygote LOG --launchers`` (the grid's) also preloads the
launcher and forks whole launches (``swarm launch ...``, each in its own session). Such a
launcher is warm before it parses its flags, so it forks its own template from itself at once
(:func:`take_held`): its router and children then start with nothing left to load.

Requests are JSON lines on the template's stdin: ``{argv, env, log, title, parent}`` (and
``entry: "launch"``, ``cwd`` for a launch); replies JSON lines ``{pid}`` (or ``{error}``) on
the stdout it was given (its own output goes to LOG). The template serves until its stdin
closes. Nothing here touches what a child computes: the same modules run the same code, only
loaded earlier.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import importlib
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, NoReturn

PRELOAD = ("numpy", "zenoh", "pybullet", "agent.cli", "agent.node", "worldsim.cli",
           "worldsim.server", "netem.cli", "netem.broker")
"""What the children import before their first tick (their command functions import lazily)."""
LAUNCHER_PRELOAD = ("launch.cli", "launch.console", "launch.run", "launch.router",
                    "swarm.metrics", "worldsim.worlds")
"""What a launcher imports besides (a grid's template forks launchers)."""

_PR_SET_PDEATHSIG = 1
_CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
_PR_SET_CHILD_SUBREAPER = 36
READY_TIMEOUT = 60.0
"""Wall seconds the launcher waits for a reply (the first one waits for the preload)."""


class TemplateError(RuntimeError):
    """The template cannot fork children (the launcher then starts them as before)."""


def die_with_parent() -> None:
    """SIGTERM to this process when its parent dies, even by SIGKILL (a forked child's parent:
    the launcher, once it is re-parented; a spawned one's: between fork and exec)."""
    _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


class Template:
    """The launcher's end of a template: have it fork children, stop it."""

    def __init__(self, proc: subprocess.Popen | ForkedChild, requests: IO[bytes],
                 replies: IO[bytes], *, warm: bool = False) -> None:
        self.pid = proc.pid
        self.warm = warm
        """Ready at once (forked from a warm launcher): it may fork the router too."""
        self._requests, self._replies, self._proc = requests, replies, proc
        self._lock = threading.Lock()

    @classmethod
    def spawn(cls, log: Path, env: dict[str, str], launchers: bool = False) -> Template:
        """A new template process, preloading (``launchers``: a grid's, that forks launches)."""
        if _prctl(_PR_SET_CHILD_SUBREAPER, 1) != 0:
            raise TemplateError("this system cannot re-parent a forked child to the launcher")
        argv = [sys.executable, "-m", "launch.zygote", str(log)]
        proc = subprocess.Popen(argv + (["--launchers"] if launchers else []),
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                preexec_fn=die_with_parent, env={**os.environ, **env})
        assert proc.stdin is not None and proc.stdout is not None
        return cls(proc, proc.stdin, proc.stdout)

    def cpu(self) -> float:
        """CPU seconds the template (and its intermediates) used so far."""
        return proc_cpu(self.pid, children=True)

    def fork(self, argv: list[str], env: dict[str, str], log: Path, title: str, *,
             launch_in: Path | None = None) -> ForkedChild:
        """A child running ``python -m launch.child *argv`` (with ``launch_in``: ``swarm *argv``
        in that directory, in a session of its own); TemplateError if the template cannot (it
        died, or did not answer within READY_TIMEOUT)."""
        request: dict[str, Any] = {"argv": argv, "env": env, "log": str(log), "title": title,
                                   "parent": os.getpid()}
        if launch_in is not None:
            request |= {"entry": "launch", "cwd": str(launch_in)}
        with self._lock:
            if self._requests.closed:
                raise TemplateError("the template is closed")
            try:
                self._requests.write((json.dumps(request) + "\n").encode())
                self._requests.flush()
            except OSError as exc:
                raise TemplateError(f"the template is gone: {exc}") from None
            ready, _, _ = select.select([self._replies], [], [], READY_TIMEOUT)
            line = self._replies.readline() if ready else b""
        if not line:
            self.close(kill=True)
            raise TemplateError("the template did not answer" if not ready else
                                "the template died")
        reply = json.loads(line)
        if "pid" not in reply:
            raise TemplateError(f"the template could not fork: {reply.get('error')}")
        return ForkedChild(int(reply["pid"]), title)

    def close(self, kill: bool = False) -> None:
        """End the template (its children are the launcher's: they go on)."""
        if not self._requests.closed:
            try:
                self._requests.close()
            except OSError:
                pass
        if kill:
            self._proc.kill()
        try:
            self._proc.wait(5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._replies.close()


class ForkedChild:
    """A forked child as the launcher sees it: the part of ``subprocess.Popen`` it uses."""

    def __init__(self, pid: int, title: str) -> None:
        self.pid = pid
        self.args = title
        self.returncode: int | None = None
        self.cpu_at_exit: float | None = None
        """All the CPU seconds it used, once it has exited and been waited for."""
        self._lock = threading.Lock()

    def poll(self) -> int | None:
        with self._lock:
            if self.returncode is None:
                try:
                    pid, status, usage = os.wait4(self.pid, os.WNOHANG)
                except ChildProcessError:  # reaped elsewhere: its status is lost
                    self.returncode = 255
                    return self.returncode
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
                    self.cpu_at_exit = usage.ru_utime + usage.ru_stime
            return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while (code := self.poll()) is None:
            if end is not None and time.monotonic() >= end:
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            time.sleep(0.005)
        return code

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def proc_cpu(pid: int, children: bool = False) -> float:
    """User + system CPU seconds of a live process from /proc (with ``children``: plus those
    of its children it has waited for); 0.0 once it is gone."""
    fields = _stat_fields(pid)
    if fields is None:
        return 0.0
    ticks = int(fields[11]) + int(fields[12])
    if children:
        ticks += int(fields[13]) + int(fields[14])
    return ticks / _CLOCK_TICKS


def _stat_fields(pid: int) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the ")" closing the command name (state, ppid,
    pgrp, session, ...), or None once the process is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _session_children(session: int) -> list[int]:
    """This process's children in ``session``, from /proc."""
    try:
        pids = [int(e.name) for e in os.scandir("/proc") if e.name.isdigit()]
    except OSError:
        return []  # no /proc: no subreaper either (Linux only)
    me = os.getpid()
    return [pid for pid in pids if (f := _stat_fields(pid)) is not None
            and int(f[1]) == me and int(f[3]) == session]


def reap_session(session: int, timeout: float) -> int:
    """Wait for the processes of a finished launch's ``session`` that were re-parented to this
    process (a subreaper) because the launcher died first; returns how many. They die of
    PDEATHSIG; one still alive after ``timeout`` is killed. Unwaited for, each would stay a
    zombie of this process until it ends (a grid: hours)."""
    end, reaped = time.monotonic() + timeout, 0
    while pids := _session_children(session):
        for pid in pids:
            late = time.monotonic() >= end
            if late:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            try:
                done, _ = os.waitpid(pid, 0 if late else os.WNOHANG)
            except ChildProcessError:
                done = pid  # waited for elsewhere
            reaped += int(done == pid)
        time.sleep(0.05)
    return reaped


def _prctl(option: int, value: int) -> int:
    try:
        return int(ctypes.CDLL("libc.so.6", use_errno=True).prctl(option, value))
    except (OSError, AttributeError):
        return -1


def main(argv: list[str]) -> int:
    if len(argv) not in (1, 2) or argv[1:] not in ([], ["--launchers"]):
        print("usage: python -m launch.zygote LOG [--launchers]", file=sys.stderr)
        return 2
    reply = os.fdopen(os.dup(1), "w", buffering=1)
    _output_to(argv[0])
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is for the launcher and the children
    _preload(launchers=len(argv) == 2)
    serve(sys.stdin, reply)
    return 0


def serve(requests: IO[str], reply: IO[str]) -> None:
    """Fork a child per request line until ``requests`` ends (a forked child exits from
    inside: ``_leave``)."""
    for line in requests:
        try:
            request = json.loads(line)
            pid = _fork_child(request, reply.fileno())
        except (ValueError, KeyError, TypeError, OSError) as exc:
            reply.write(json.dumps({"error": f"{type(exc).__name__}: {exc}"}) + "\n")
            continue
        reply.write(json.dumps({"pid": pid}) + "\n")


def _output_to(path: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _preload(launchers: bool) -> None:
    """Import what the children (and a launcher) use and load every compiled kernel; a failure
    here costs only speed (the child imports or compiles it itself), so it is reported, never
    fatal."""
    from launch import kernel_cache

    started = time.process_time()
    extra = LAUNCHER_PRELOAD if launchers else ()
    for name in (*PRELOAD, *kernel_cache.KERNEL_MODULES, *extra):
        try:
            module = importlib.import_module(name)
            warm = getattr(module, "warm_kernels", None)
            if warm is not None:
                warm()
        except Exception as exc:  # noqa: BLE001 - any failure only loses the head start
            print(f"zygote: could not preload {name}: {exc!r}", flush=True)
    print(f"zygote: preloaded in {time.process_time() - started:.2f} s of CPU", flush=True)


def _fork_child(request: dict[str, Any], reply_fd: int) -> int:
    """Fork the child ``request`` describes through an intermediate; returns its pid once the
    intermediate has exited, i.e. once the child is the launcher's."""
    child = _Request.read(request)
    r, w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    _c_flush()  # C stdio buffers (pybullet prints) would otherwise be flushed by every child
    mid = os.fork()
    if mid == 0:  # the intermediate: fork the child, say its pid, vanish
        os.close(r)
        intermediate = os.getpid()
        try:
            pid = os.fork()
        except OSError:
            os._exit(1)
        if pid == 0:
            os.close(w)
            _become_child(child, intermediate, reply_fd)
        os.write(w, str(pid).encode())
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        said = f.read()
    os.waitpid(mid, 0)
    if not said:
        raise OSError("the intermediate process could not fork")
    return int(said)


@dataclass(frozen=True)
class _Request:
    """One fork request, checked."""

    argv: list[str]
    env: dict[str, str]
    log: str
    title: str
    parent: int
    launch_in: str | None
    """A launch's working directory (None: a launcher's child)."""

    @classmethod
    def read(cls, r: dict[str, Any]) -> _Request:
        entry = r.get("entry", "child")
        if entry not in ("child", "launch"):
            raise ValueError(f"entry {entry!r}: not child or launch")
        return cls([str(a) for a in r["argv"]], {str(k): str(v) for k, v in r["env"].items()},
                   str(r["log"]), str(r["title"]), int(r["parent"]),
                   str(r["cwd"]) if entry == "launch" else None)


def _become_child(child: _Request, intermediate: int, reply_fd: int) -> None:
    """The forked child: become the launcher's child, then run ``launch.child.main(argv)``
    (or, for a launch, ``swarm *argv``), and exit with its code (``_leave``)."""
    while os.getppid() == intermediate:  # until the intermediate's exit re-parents us
        time.sleep(0.0002)
    die_with_parent()
    if os.getppid() != child.parent:  # the launcher died, or is no subreaper: nobody would wait
        os._exit(1)
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, reply_fd):  # the template's pipes; their file objects close them at exit
        os.dup2(null, fd)
    os.close(null)
    sys.stdin = open(0, closefd=False)  # noqa: SIM115 - the process's stdin from here on
    _output_to(child.log)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.environ.update(child.env)
    _set_title(child.title)
    if child.launch_in is not None:
        os.setsid()  # its own process group, which the grid stops as one
        os.chdir(child.launch_in)
        sys.argv = ["swarm", *child.argv]
        _hold_template()
        from launch.cli import app

        try:
            app(args=child.argv, prog_name="swarm")  # exits by SystemExit
        except SystemExit as exc:
            _leave(exc.code)
        _leave(0)
    sys.argv = ["launch.child", *child.argv]
    from launch.child import main as child_main

    try:
        _leave(child_main(child.argv))
    except SystemExit as exc:
        _leave(exc.code)


def _leave(code: object) -> NoReturn:
    """Exit with ``code`` (SystemExit's) as the interpreter would, but without its teardown
    (as multiprocessing's forked processes do): the objects need no freeing in a process that
    ends, and freeing them copies every page shared with the template."""
    if code is not None and not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    threading._shutdown()  # type: ignore[attr-defined]  # non-daemon threads, as at exit
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    _c_flush()
    os._exit(code or 0)


_held: Template | None = None
"""A warm launcher's own template, forked before it started anything (``take_held``)."""


def _hold_template() -> None:
    """Fork this warm process into a template of its own, while it is still one thread."""
    global _held
    if _prctl(_PR_SET_CHILD_SUBREAPER, 1) != 0:
        return  # its children could not be its own: it spawns a template as usual
    req_r, req_w = os.pipe()
    rep_r, rep_w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    _c_flush()
    pid = os.fork()
    if pid == 0:
        os.close(req_w)
        os.close(rep_r)
        os.dup2(req_r, 0)
        os.close(req_r)
        die_with_parent()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _set_title("swarm launch template")
        serve(open(0, closefd=False), os.fdopen(rep_w, "w", buffering=1))  # noqa: SIM115
        os._exit(0)  # the launcher closed its end (the children it forked left from inside)
    os.close(req_r)
    os.close(rep_w)
    _held = Template(ForkedChild(pid, "swarm launch template"), os.fdopen(req_w, "wb"),
                     os.fdopen(rep_r, "rb"), warm=True)
    atexit.register(_drop_held)  # a launch that ends before it starts its children


def take_held() -> Template | None:
    """This launcher's own warm template, if it has one (once)."""
    global _held
    held, _held = _held, None
    return held


def _drop_held() -> None:
    held = take_held()
    if held is not None:
        held.close()


def _set_title(title: str) -> None:
    try:
        from setproctitle import setproctitle
    except ImportError:  # ps shows the template's command line instead
        return
    setproctitle(title)


def _c_flush() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


if __name__ == "__main__":  # run as launch.zygote, not __main__: a launcher's held template
    from launch import zygote  # must be the very module launch.supervise reads it from

    sys.exit(zygote.main(sys.argv[1:]))
