"""``zygote.reap_session``: a subreaper waits for what a launcher that died first left it.

Real processes, in a subprocess of their own, so the test process does not become a subreaper:
a "launcher" opens its session, forks a child that exits at once and one that would sleep for
a minute, and dies; both are re-parented to the subreaper, the first as a zombie.
"""

from __future__ import annotations

import json
import subprocess
import sys

from tests.paths import ROOT

SCRIPT = r"""
import json, os, time
from launch import zygote
assert zygote._prctl(zygote._PR_SET_CHILD_SUBREAPER, 1) == 0
launcher = os.fork()
if launcher == 0:
    os.setsid()
    for delay in (0.0, 60.0):
        if os.fork() == 0:
            time.sleep(delay)
            os._exit(0)
    os._exit(0)
os.waitpid(launcher, 0)
time.sleep(0.3)
before = zygote._session_children(launcher)
t0 = time.monotonic()
reaped = zygote.reap_session(launcher, 1.0)
print(json.dumps({"before": len(before), "reaped": reaped,
                  "after": len(zygote._session_children(launcher)),
                  "waited": time.monotonic() - t0,
                  "other_session": zygote.reap_session(os.getsid(0), 1.0)}))
"""


def test_a_dead_launchers_children_are_reaped_and_a_stuck_one_killed() -> None:
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True,
                         text=True, timeout=60, check=True)
    got = json.loads(out.stdout)
    assert got["before"] == 2  # the zombie and the sleeper, both re-parented here
    assert got["reaped"] == 2 and got["after"] == 0
    assert 1.0 <= got["waited"] < 10.0  # the sleeper was killed at the timeout, not waited out
    assert got["other_session"] == 0  # nothing outside the launch's session is touched
