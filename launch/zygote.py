"""Start a run's children by forking one warm template process instead of fresh interpreters.

Each of netem, the agents and the world spends about a second of CPU before its first tick on
the same work: importing numpy, scipy, numba, zenoh and pybullet and loading the compiled
kernels from numba's cache. On two cores, four of them at once are most of a run's start-up.
The template (``python -m launch.zygote LOG``, started by the launcher) does it once, then
forks each child on request. The child is the launcher's own: it forks through an intermediate
that exits at once, so the kernel re-parents it to the launcher (a child subreaper), which
waits for it like any child. ps shows it with the command line it would have had
(setproctitle), it gets SIGTERM when the launcher dies (PR_SET_PDEATHSIG, as every child), and
it exits through the interpreter's normal shutdown, as ``python -m launch.child`` would.

Requests are JSON lines on the template's stdin: ``{argv, env, log, title, parent}``; replies
JSON lines ``{pid}`` (or ``{error}``) on the stdout it was given (its own output goes to LOG).
The template serves until its stdin closes. Nothing here touches what a child computes: the
same modules run the same code, only loaded earlier.
"""

from __future__ import annotations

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
from pathlib import Path
from typing import IO, Any

PRELOAD = ("numpy", "zenoh", "pybullet", "agent.cli", "agent.node", "worldsim.cli",
           "worldsim.server", "netem.cli", "netem.broker")
"""What the children import before their first tick (their command functions import lazily)."""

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
    """The launcher's end: start the template, have it fork children, stop it."""

    def __init__(self, log: Path, env: dict[str, str]) -> None:
        if _prctl(_PR_SET_CHILD_SUBREAPER, 1) != 0:
            raise TemplateError("this system cannot re-parent a forked child to the launcher")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "launch.zygote", str(log)], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, preexec_fn=die_with_parent, env={**os.environ, **env})
        self._lock = threading.Lock()

    def cpu(self) -> float:
        """CPU seconds the template (and its intermediates) used so far."""
        return proc_cpu(self._proc.pid, children=True)

    def fork(self, argv: list[str], env: dict[str, str], log: Path, title: str,
             ) -> ForkedChild:
        """A child running ``python -m launch.child *argv``; TemplateError if the template
        cannot (it died, or did not answer within READY_TIMEOUT)."""
        request = {"argv": argv, "env": env, "log": str(log), "title": title,
                   "parent": os.getpid()}
        with self._lock:
            stdin, stdout = self._pipes()
            try:
                stdin.write((json.dumps(request) + "\n").encode())
                stdin.flush()
            except OSError as exc:
                raise TemplateError(f"the template is gone: {exc}") from None
            ready, _, _ = select.select([stdout], [], [], READY_TIMEOUT)
            line = stdout.readline() if ready else b""
        if not line:
            self.close(kill=True)
            raise TemplateError("the template did not answer" if not ready else
                                f"the template died (exit {self._proc.poll()})")
        reply = json.loads(line)
        if "pid" not in reply:
            raise TemplateError(f"the template could not fork: {reply.get('error')}")
        return ForkedChild(int(reply["pid"]), title)

    def _pipes(self) -> tuple[IO[bytes], IO[bytes]]:
        if self._proc.stdin is None or self._proc.stdout is None or self._proc.stdin.closed:
            raise TemplateError("the template is closed")
        return self._proc.stdin, self._proc.stdout

    def close(self, kill: bool = False) -> None:
        """End the template (its children are the launcher's: they go on)."""
        if self._proc.stdin is not None and not self._proc.stdin.closed:
            try:
                self._proc.stdin.close()
            except OSError:
                pass
        if kill:
            self._proc.kill()
        try:
            self._proc.wait(5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        if self._proc.stdout is not None:
            self._proc.stdout.close()


class ForkedChild:
    """A forked child as the launcher sees it: the part of ``subprocess.Popen`` it uses."""

    def __init__(self, pid: int, title: str) -> None:
        self.pid = pid
        self.args = title
        self.returncode: int | None = None
        self._lock = threading.Lock()

    def poll(self) -> int | None:
        with self._lock:
            if self.returncode is None:
                try:
                    pid, status = os.waitpid(self.pid, os.WNOHANG)
                except ChildProcessError:  # reaped elsewhere: its status is lost
                    self.returncode = 255
                    return self.returncode
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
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
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return 0.0
    ticks = int(fields[11]) + int(fields[12])
    if children:
        ticks += int(fields[13]) + int(fields[14])
    return ticks / _CLOCK_TICKS


def _prctl(option: int, value: int) -> int:
    try:
        return int(ctypes.CDLL("libc.so.6", use_errno=True).prctl(option, value))
    except (OSError, AttributeError):
        return -1


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m launch.zygote LOG", file=sys.stderr)
        return 2
    reply = os.fdopen(os.dup(1), "w", buffering=1)
    _output_to(argv[0])
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is for the launcher and the children
    _preload()
    for line in sys.stdin:
        try:
            request = json.loads(line)
            pid = _fork_child(request, reply.fileno())
        except (ValueError, KeyError, TypeError, OSError) as exc:
            reply.write(json.dumps({"error": f"{type(exc).__name__}: {exc}"}) + "\n")
            continue
        reply.write(json.dumps({"pid": pid}) + "\n")
    return 0


def _output_to(path: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _preload() -> None:
    """Import what the children use and load every compiled kernel; a failure here costs only
    speed (the child imports or compiles it itself), so it is reported, never fatal."""
    from launch import kernel_cache

    started = time.process_time()
    for name in (*PRELOAD, *kernel_cache.KERNEL_MODULES):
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
    argv, env = [str(a) for a in request["argv"]], {str(k): str(v) for k, v in
                                                     request["env"].items()}
    log, title, parent = str(request["log"]), str(request["title"]), int(request["parent"])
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
            _become_child(argv, env, log, title, parent, intermediate, reply_fd)
        os.write(w, str(pid).encode())
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        said = f.read()
    os.waitpid(mid, 0)
    if not said:
        raise OSError("the intermediate process could not fork")
    return int(said)


def _become_child(argv: list[str], env: dict[str, str], log: str, title: str, parent: int,
                  intermediate: int, reply_fd: int) -> None:
    """The forked child: become the launcher's child, then run ``launch.child.main(argv)``.
    Ends with SystemExit, which unwinds the template's frames above it and exits through the
    interpreter's normal shutdown."""
    while os.getppid() == intermediate:  # until the intermediate's exit re-parents us
        time.sleep(0.0002)
    die_with_parent()
    if os.getppid() != parent:  # the launcher died, or is no subreaper: nobody would wait
        os._exit(1)
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, reply_fd):  # the template's pipes; their file objects close them at exit
        os.dup2(null, fd)
    os.close(null)
    sys.stdin = open(0, closefd=False)  # noqa: SIM115 - the process's stdin from here on
    _output_to(log)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.environ.update(env)
    _set_title(title)
    sys.argv = ["launch.child", *argv]
    from launch.child import main as child_main

    raise SystemExit(child_main(argv))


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


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
