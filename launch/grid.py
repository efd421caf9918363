"""The paper's experiment grid: every configuration x seed as one whole ``swarm launch`` run.

{voronoi, kmedoids} x {glob, loc} x {std, ext, samp} (x {geodesic, euclidean}) x seeds, per
world. A run is one ``python -m launch.cli launch`` subprocess in its own process group (so an
interrupted grid can stop it and everything it started), writing ``DIR/runs/<config>/<seed>``;
``swarm launch`` gives each run its own run id and router port, so runs never hear each other.

The grid is resumable because a run directory holding ``metrics.json`` is complete and never
redone; one without it is a run that was cut short and is started again from scratch. Runs
that fail are recorded in ``DIR/failures.jsonl`` and the grid goes on.

With ``--cluster`` the same runs go to an existing Dask cluster: each task runs one launch on a
worker, in a scratch directory, and returns the run directory's files, written back into DIR.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from launch.supervise import Process
from launch.zygote import Template, TemplateError, reap_session

METHODS = ("voronoi", "kmedoids")
METHOD_LABEL = {"voronoi": "Voronoi", "kmedoids": "K-medoid"}
COMMS = ("glob", "loc")
EXTS = ("std", "ext", "samp")
METRICS = ("geodesic", "euclidean")
PAPER_WORLDS = ("maze", "subt")
GRACE = 20.0
"""Seconds a stopped run gets to finish its logs before its process group is killed."""
DEFAULT_TIMEOUT = 6 * 3600.0


@dataclass(frozen=True)
class RunSpec:
    """One run of the grid: a configuration and a seed, and the launch flags that make it."""

    world: str
    method: str
    metric: str
    comm: str
    ext: str
    seed: int
    agents: int | None = None
    max_time: float | None = None
    wall_limit: float | None = None
    plugins: tuple[str, ...] = ()
    """Modules each run loads (``--plugin``), for methods the plugins register."""
    settings: tuple[str, ...] = ()
    """``--set KEY=VALUE`` flags every run gets (a study's fields)."""
    world_path: str | None = None
    """A user's world file (``world`` is then its name, the file's stem)."""

    @property
    def config(self) -> str:
        return f"{self.world}-{self.method}-{self.metric}-{self.comm}-{self.ext}"

    @property
    def rel_dir(self) -> Path:
        return Path("runs") / self.config / str(self.seed)

    @property
    def name(self) -> str:
        return f"{self.config}/{self.seed}"

    def argv(self, out: Path) -> list[str]:
        """The launch command; the interpreter running the grid, so no PATH is needed."""
        argv = [sys.executable, "-m", "launch.cli", "launch", "--world",
                self.world_path or self.world,
                "--method", self.method, "--metric", self.metric, "--comm", self.comm,
                "--ext", self.ext, "--seed", str(self.seed), "--out", str(out), "--quiet",
                "--stop-on-loss"]  # a run that lost a UAV is not a data point of the grid
        for flag, value in (("--agents", self.agents), ("--max-time", self.max_time),
                            ("--wall-limit", self.wall_limit)):
            if value is not None:
                argv += [flag, str(value)]
        for module in self.plugins:
            argv += ["--plugin", module]
        for item in self.settings:
            argv += ["--set", item]
        return argv

    @property
    def timeout(self) -> float:
        return (self.wall_limit or DEFAULT_TIMEOUT) + 2 * GRACE + 60.0


def grid(worlds: Iterable[str], runs: int, *, metrics: Iterable[str] = ("geodesic",),
         methods: Iterable[str] = METHODS, comms: Iterable[str] = COMMS,
         exts: Iterable[str] = EXTS, agents: int | None = None, max_time: float | None = None,
         wall_limit: float | None = None, plugins: Iterable[str] = (),
         settings: Iterable[str] = ()) -> list[RunSpec]:
    """Every run, seeds innermost-last so early results already cover every configuration."""
    configs = [(w, m, d, c, e) for w in worlds for d in metrics for c in comms for e in exts
               for m in methods]
    return [RunSpec(world_name(w), m, d, c, e, s, agents, max_time, wall_limit, tuple(plugins),
                    tuple(settings), None if world_name(w) == w else str(Path(w).resolve()))
            for s in range(runs) for (w, m, d, c, e) in configs]


def world_name(world: str) -> str:
    """A built-in world's name, or a world file's stem (``caves.png`` -> ``caves``)."""
    return Path(world).stem if Path(world).suffix in WORLD_FILES else world


WORLD_FILES = (".png", ".json")


def method_label(method: str) -> str:
    """How tables and plots name a method: the paper's label, else its plugin's, else the name
    as it is (the plugin must be loaded in this process for its label to be known)."""
    if method in METHOD_LABEL:
        return METHOD_LABEL[method]
    from agent.partition import METHODS as REGISTERED

    return REGISTERED.label(method)


def ordered(present: Iterable[str], paper: tuple[str, ...]) -> list[str]:
    """The paper's names (always, in its order), then the others present, sorted."""
    return [*paper, *sorted(set(present) - set(paper))]


def is_done(out: Path, spec: RunSpec) -> bool:
    return (out / spec.rel_dir / "metrics.json").exists()


# --------------------------------------------------------------------------- one run


@dataclass
class Outcome:
    spec: RunSpec
    ok: bool
    returncode: int | None
    wall: float
    reason: str = ""
    tail: str = ""
    where: str = ""
    """The Dask worker that ran it (empty: this machine)."""


class ProcessGroups:
    """The launch subprocesses running now, so an interrupt can stop exactly those."""

    def __init__(self) -> None:
        self._procs: set[Process] = set()
        self._lock = threading.Lock()
        self.stopping = threading.Event()

    def add(self, proc: Process) -> None:
        with self._lock:
            self._procs.add(proc)

    def discard(self, proc: Process) -> None:
        with self._lock:
            self._procs.discard(proc)

    def stop_all(self) -> None:
        """SIGTERM every group (launch then finishes its logs), SIGKILL what is left."""
        self.stopping.set()
        with self._lock:
            procs = list(self._procs)
        for p in procs:
            _signal_group(p, signal.SIGTERM)
        end = time.monotonic() + GRACE
        for p in procs:
            try:
                p.wait(max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(p, signal.SIGKILL)
                p.wait()


def _signal_group(proc: Process, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def execute(spec: RunSpec, run_dir: Path, groups: ProcessGroups | None = None,
            template: Template | None = None) -> Outcome:
    """Run one launch into ``run_dir`` (cleared first), as its own process group: forked from
    the grid's warm ``template`` if there is one, else a new interpreter."""
    run_dir = run_dir.absolute()  # the launch runs in its parent: a relative --out would nest
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    log_path = run_dir / "launch.log"
    t0 = time.monotonic()
    if groups is not None and groups.stopping.is_set():
        return Outcome(spec, False, None, 0.0, "grid interrupted before the start")
    proc = _start(spec.argv(run_dir), log_path, run_dir.parent, template)
    if groups is not None:
        groups.add(proc)
    reason = ""
    try:
        proc.wait(spec.timeout)
    except subprocess.TimeoutExpired:
        reason = f"timeout after {spec.timeout:.0f} s"
        _signal_group(proc, signal.SIGTERM)
        try:
            proc.wait(GRACE)
        except subprocess.TimeoutExpired:
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
    finally:
        if groups is not None:
            groups.discard(proc)
    reap_session(proc.pid, GRACE)  # what a launcher killed first left to this subreaper
    if reason or (groups is not None and groups.stopping.is_set()):
        # launch writes metrics.json even when stopped; a cut run must be redone, not kept.
        reason = reason or "grid interrupted"
        (run_dir / "metrics.json").unlink(missing_ok=True)
    ok, why = _completed(run_dir)
    reason = reason or why or ("" if ok else f"no metrics.json (exit {proc.returncode})")
    return Outcome(spec, ok, proc.returncode, time.monotonic() - t0, reason,
                   "" if ok else _tail(log_path))


def _start(argv: list[str], log_path: Path, cwd: Path, template: Template | None) -> Process:
    """``argv`` (``python -m launch.cli launch ...``) forked warm, or else spawned."""
    if template is not None:
        try:
            return template.fork(argv[3:], {}, log_path, " ".join(argv), launch_in=cwd)
        except TemplateError as exc:
            print(f"grid: a run starts as a new interpreter: {exc}", file=sys.stderr)
    with open(log_path, "wb") as log:
        return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, cwd=cwd)


def _completed(run_dir: Path) -> tuple[bool, str]:
    """A run succeeded when it wrote metrics.json and none of its processes died; one whose
    process died is still complete (kept, not redone) but recorded as a failure."""
    path = run_dir / "metrics.json"
    if not path.exists():
        return False, ""
    try:
        died = json.loads(path.read_text()).get("failed_processes") or []
    except (OSError, json.JSONDecodeError):
        return False, "unreadable metrics.json"
    return not died, f"process died: {', '.join(died)}" if died else ""


def _tail(path: Path, lines: int = 12) -> str:
    try:
        with open(path, errors="replace") as f:
            return "".join(deque(f, maxlen=lines))
    except OSError:
        return ""


def remote_run(spec_fields: dict[str, Any]) -> dict[str, Any]:
    """A Dask task: one launch in a scratch directory; the run directory's files as bytes."""
    spec = RunSpec(**{**spec_fields, "plugins": tuple(spec_fields.get("plugins", ())),
                      "settings": tuple(spec_fields.get("settings", ()))})
    scratch = Path(tempfile.mkdtemp(prefix="swarm-grid-"))
    try:
        out = execute(spec, scratch / "run")
        files = {str(p.relative_to(scratch / "run")): p.read_bytes()
                 for p in sorted((scratch / "run").rglob("*")) if p.is_file()}
        return {"ok": out.ok, "returncode": out.returncode, "wall": out.wall,
                "reason": out.reason, "tail": out.tail, "files": files,
                "worker": _worker_address()}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _worker_address() -> str:
    from distributed import get_worker

    try:
        return str(get_worker().address)
    except ValueError:  # not in a worker (a task run by hand)
        return ""


def write_files(run_dir: Path, files: dict[str, bytes]) -> None:
    """A run gathered from a worker: metrics.json last, so a cut copy is never 'done'."""
    if run_dir.exists():
        shutil.rmtree(run_dir)
    for rel in sorted(files, key=lambda r: r == "metrics.json"):
        path = run_dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(files[rel])


# --------------------------------------------------------------------------- the grid


class Progress:
    """One line per finished run, with counts and an ETA from this session's run times."""

    def __init__(self, total: int, already: int, jobs: int,
                 echo: Callable[[str], None]) -> None:
        self.total, self.done, self.jobs, self.echo = total, already, max(1, jobs), echo
        self.failed = 0
        self.walls: list[float] = []
        self.outcomes: list[Outcome] = []

    def record(self, out: Outcome) -> None:
        self.outcomes.append(out)
        self.done += 1
        self.failed += 0 if out.ok else 1
        self.walls.append(out.wall)
        remaining = self.total - self.done
        eta = remaining * (sum(self.walls) / len(self.walls)) / self.jobs
        status = "ok  " if out.ok else "FAIL"
        self.echo(f"[{self.done:>{len(str(self.total))}}/{self.total}] {status} {out.spec.name}"
                  f"  {out.wall:6.1f} s  | {self.failed} failed  ETA {_duration(eta)}"
                  + (f"  on {out.where}" if out.where else "")
                  + ("" if out.ok else f"  ({out.reason})"))


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    return f"{h}h{rem // 60:02d}m" if h else f"{rem // 60}m{rem % 60:02d}s"


def record_failure(out_dir: Path, out: Outcome) -> None:
    entry = {"run": out.spec.name, "spec": asdict(out.spec), "returncode": out.returncode,
             "reason": out.reason, "wall": out.wall, "tail": out.tail, "when": time.time()}
    with open(out_dir / "failures.jsonl", "a") as f:
        f.write(json.dumps(entry) + "\n")


def write_grid_file(out_dir: Path, specs: list[RunSpec], jobs: int, cluster: str | None,
                    ) -> None:
    """What was asked for, merged with what the directory already held (a study may add its
    configurations to a grid), and the sessions that ran it so far."""
    old = read_grid_file(out_dir)
    configs = sorted({*old.get("configs", []), *(s.config for s in specs)})
    info = {**old, "worlds": sorted({*old.get("worlds", []), *(s.world for s in specs)}),
            "configs": configs, "runs": max([s.seed + 1 for s in specs] + [old.get("runs", 0)]),
            "agents": specs[0].agents, "max_time": specs[0].max_time, "jobs": jobs,
            "cluster": cluster, "sessions": old.get("sessions", [])}
    _write_json(out_dir / "grid.json", info)


def read_grid_file(out_dir: Path) -> dict[str, Any]:
    try:
        info = json.loads((out_dir / "grid.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return info if isinstance(info, dict) else {}


def record_session(out_dir: Path, started: float, jobs: int, cluster: str | None,
                   outcomes: list[Outcome], study: str = "paper",
                   configs: list[str] | None = None) -> None:
    """One invocation's measured wall time and runs, appended to grid.json's sessions: the
    grid's own wall time is their sum, however many sessions it took. ``study`` and its
    ``configs`` say which runs it was for, so a study sharing the grid's directory (Euclidean)
    keeps its own wall time."""
    info = read_grid_file(out_dir)
    info.setdefault("sessions", []).append({
        "started": round(started, 1), "wall": round(time.time() - started, 1), "jobs": jobs,
        "cluster": cluster, "runs": len(outcomes), "ok": sum(o.ok for o in outcomes),
        "code": code_version(), "environment": environment(), "study": study,
        "configs": sorted(set(configs or (o.spec.config for o in outcomes)))})
    _write_json(out_dir / "grid.json", info)


ENVIRONMENT_PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "eclipse-zenoh", "pybullet")
"""The libraries whose arithmetic a run's last digits depend on, beside the code."""


def environment() -> dict[str, str]:
    """Python, the CPU and the numeric libraries of this session: a seed gives the same run on
    the same code and environment; another numpy or CPU may change a metric's last digits, and
    a run whose choices hinge on a near tie may go another way."""
    from importlib import metadata

    env = {"python": platform.python_version(), "cpu": _cpu_model()}
    for name in ENVIRONMENT_PACKAGES:
        try:
            env[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            env[name] = "missing"
    return env


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


CODE_PATHS = ("swarm", "agent", "worldsim", "netem", "launch", "pyproject.toml")
"""What a run's behaviour depends on (a grid's own results in docs/ do not make it dirty)."""


def code_version() -> str:
    """The commit the runs' code is at (``+dirty`` with uncommitted changes), else the
    installed version: which code made a session's runs."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"],
                              capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                *CODE_PATHS], cwd=here.parent, capture_output=True, text=True,
                               timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        head = None
    if head is None or head.returncode != 0:
        from importlib import metadata

        return f"swarm-explore {metadata.version('swarm-explore')}"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def _write_json(path: Path, info: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(info, indent=2) + "\n")
    tmp.replace(path)


def run_grid(specs: list[RunSpec], out_dir: Path, *, jobs: int, cluster: str | None = None,
             echo: Callable[[str], None] | None = None, study: str = "paper") -> list[Outcome]:
    """Every run not done yet, ``jobs`` at once; returns this session's outcomes."""
    echo = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
    out_dir.mkdir(parents=True, exist_ok=True)
    write_grid_file(out_dir, specs, jobs, cluster)
    todo = [s for s in specs if not is_done(out_dir, s)]
    echo(f"grid: {len(specs)} runs, {len(specs) - len(todo)} already done, {len(todo)} to run"
         f" ({jobs} at once{' on ' + cluster if cluster else ''})")
    progress = Progress(len(specs), len(specs) - len(todo), jobs, echo)
    if not todo:
        return []
    runner = _run_on_cluster if cluster else _run_locally
    started = time.time()
    try:
        return runner(todo, out_dir, jobs, progress, cluster)
    finally:  # an interrupted session's wall time and runs count too
        record_session(out_dir, started, jobs, cluster, progress.outcomes, study,
                       [s.config for s in specs])


def _finish(out_dir: Path, outcome: Outcome, progress: Progress) -> Outcome:
    if not outcome.ok:
        record_failure(out_dir, outcome)
    progress.record(outcome)
    return outcome


def _run_locally(todo: list[RunSpec], out_dir: Path, jobs: int, progress: Progress,
                 _cluster: str | None) -> list[Outcome]:
    groups = ProcessGroups()
    outcomes: list[Outcome] = []
    template = _grid_template(progress.echo)
    pool = ThreadPoolExecutor(max_workers=jobs)
    try:
        pending: set[Future] = {pool.submit(execute, s, out_dir / s.rel_dir, groups, template)
                                for s in todo}
        while pending:
            finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in finished:
                outcomes.append(_finish(out_dir, fut.result(), progress))
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        groups.stop_all()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        if template is not None:
            template.close()
    return outcomes


def _grid_template(echo: Callable[[str], None]) -> Template | None:
    """One warm process that forks every launch of this session (launch/zygote.py): a run
    then pays for no imports and no kernel loading, its own or its children's. None (runs
    are new interpreters, as with ``swarm launch``) if it cannot start."""
    from launch import kernel_cache
    from launch.run import CHILD_ENV

    kernel_cache.warm()
    log = Path(tempfile.gettempdir()) / f"swarm-grid-template-{os.getpid()}.log"
    try:
        template = Template.spawn(log, CHILD_ENV, launchers=True)
    except (TemplateError, OSError) as exc:
        echo(f"grid: runs start as new interpreters ({exc})")
        return None
    return template


def _run_on_cluster(todo: list[RunSpec], out_dir: Path, jobs: int, progress: Progress,
                    cluster: str | None) -> list[Outcome]:
    from distributed import Client, as_completed

    outcomes: list[Outcome] = []
    with Client(cluster, timeout="30s") as client:
        queue = deque(todo)
        specs: dict[str, RunSpec] = {}

        def submit() -> Any:
            spec = queue.popleft()
            fut = client.submit(remote_run, asdict(spec), pure=False,
                                key=f"swarm-run-{spec.config}-{spec.seed}-{time.time_ns()}")
            specs[fut.key] = spec
            return fut

        running = as_completed([submit() for _ in range(min(jobs, len(queue)))])
        try:
            for fut in running:
                spec = specs.pop(fut.key)
                outcomes.append(_finish(out_dir, _gather(fut, spec, out_dir), progress))
                if queue:
                    running.add(submit())
        except KeyboardInterrupt:
            client.cancel([f for f in running.futures])
            raise
    return outcomes


def _gather(fut: Any, spec: RunSpec, out_dir: Path) -> Outcome:
    """Write a finished task's files into DIR; a task that raised is a failed run."""
    try:
        res = fut.result()
    except Exception as exc:  # noqa: BLE001 - any worker error is one failed run
        return Outcome(spec, False, None, 0.0, f"task failed: {type(exc).__name__}: {exc}")
    write_files(out_dir / spec.rel_dir, res["files"])
    ok = res["ok"] and _completed(out_dir / spec.rel_dir)[0]
    return Outcome(spec, ok, res["returncode"], res["wall"], res["reason"], res["tail"],
                   res.get("worker", ""))
