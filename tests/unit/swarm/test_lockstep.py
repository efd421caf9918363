"""The lockstep machines alone: every re-send, duplicate and timeout rule, no Zenoh, no sleep."""

from __future__ import annotations

import numpy as np

from swarm import lockstep, wire
from swarm.config import RunSettings
from swarm.lockstep import (
    RESEND,
    RESEND_AFTER,
    STOP,
    WAIT_NOTICE_EVERY,
    WORLD_GONE,
    WORLD_GONE_GRACE,
    AgentInbox,
    Inform,
    Lose,
    NetemEvent,
    NetemNotice,
    Rejoin,
    Republish,
    Resend,
    Skip,
    WorldGate,
    WorldWatch,
)

RUN = "t"


# --------------------------------------------------------------------------- agent inbox


def state(uav: int) -> wire.UavState:
    return wire.UavState(uav=uav, position=(1.0, 2.0, 1.0), velocity=(0.0, 0.0, 0.0), yaw=0.0,
                         distance=0.0, collisions=0)


def tick(k: int, agents: tuple[int, ...] = (0,), sensed: tuple[int, ...] = (),
         expect: dict[int, int] | None = None, run: str = RUN) -> wire.Tick:
    return wire.Tick(run=run, k=k, t=k * 0.1, agents=list(agents), sensed=list(sensed),
                     expect=expect or {})




def scan(k: int, uav: int = 0) -> wire.Scan:
    return wire.Scan(k=k, t=k * 0.1, uav=uav, origin=(1.0, 2.0, 1.0), yaw=0.0,
                     ends=np.zeros((1, 3), np.float32), hits=np.zeros(1, bool))


def rx(k_due: int, seq: int, src: int = 1, dst: int = 0, k_sent: int | None = None) -> wire.Rx:
    return wire.Rx(k_sent=k_due - 1 if k_sent is None else k_sent, k_due=k_due, src=src,
                   dst=dst, seq=seq, payload=bytes([src, seq]))


INFO = wire.WorldInfo(name="small", box_min=(0.0, 0.0, 0.0), box_max=(10.0, 10.0, 3.2))


def inbox_of(uav: int = 0, **kw: bool) -> AgentInbox:
    """An inbox that has the world's box (without it no tick runs)."""
    inbox = AgentInbox(uav, RUN, **kw)
    inbox.file_info(INFO)
    return inbox


def answer(inbox: AgentInbox, k: int) -> None:
    inbox.answered(wire.Answer(k=k, src=inbox.uav, path=np.zeros((0, 3), np.float32),
                               packets=[]))


def run_tick(inbox: AgentInbox, k: int, expect: dict[int, int] | None = None
             ) -> lockstep.TickInputs:
    """File tick k and this UAV's pose, take the tick, answer it."""
    inbox.file_pose(k, state(0))
    inbox.file_tick(tick(k, expect=expect))
    step = inbox.next(0.0)
    assert isinstance(step, lockstep.TickInputs) and step.tick.k == k, step
    answer(inbox, k)
    return step


def test_a_tick_runs_once_its_tick_pose_scan_and_expected_rx_are_all_here() -> None:
    inbox = inbox_of()
    inbox.file_tick(tick(0, sensed=(0,), expect={0: 2}))
    assert inbox.next(0.0) is None  # no pose yet
    inbox.file_pose(0, state(0))
    assert inbox.next(0.0) is None  # sensed: waits for its scan
    inbox.file_scan(scan(0, uav=1))  # another UAV's scan is not ours
    assert inbox.next(0.0) is None
    inbox.file_scan(scan(0))
    inbox.file_rx(rx(0, 0))
    assert inbox.next(0.0) is None  # one of the two deliveries due
    inbox.file_rx(rx(0, 1))
    step = inbox.next(0.0)
    assert isinstance(step, lockstep.TickInputs)
    assert step.pose.uav == 0 and step.scan is not None and len(step.rx) == 2
    assert inbox.done == 0 and inbox.next(0.0) is None


def test_one_agent_tick_files_the_tick_the_pose_and_the_scan() -> None:
    inbox = inbox_of()
    inbox.file_agent_tick(wire.AgentTick(tick=tick(0, sensed=(0,)), pose=state(0),
                                         scan=scan(0)))
    step = inbox.next(0.0)
    assert isinstance(step, lockstep.TickInputs) and step.scan is not None
    assert step.pose == state(0)
    # a tick that does not list this UAV comes without its pose: it is skipped, not awaited
    inbox.file_agent_tick(wire.AgentTick(tick=tick(1, agents=(1,)), pose=None, scan=None))
    assert inbox.next(0.0) is None and inbox.done == 1


def test_deliveries_come_in_an_order_that_does_not_depend_on_arrival() -> None:
    orders = []
    for arrival in ([rx(1, 0, src=2), rx(1, 1, src=1)], [rx(1, 1, src=1), rx(1, 0, src=2)]):
        inbox = inbox_of()
        run_tick(inbox, 0)
        for m in arrival:
            inbox.file_rx(m)
        orders.append([m.src for m in run_tick(inbox, 1, expect={0: 2}).rx])
    assert orders == [[1, 2], [1, 2]]


def test_a_duplicate_rx_copy_is_counted_and_dropped() -> None:
    inbox = inbox_of()
    run_tick(inbox, 0)
    inbox.file_pose(1, state(0))
    inbox.file_tick(tick(1, expect={0: 2}))
    inbox.file_rx(rx(1, 0))
    inbox.file_rx(rx(1, 0))  # netem re-sent it: one copy is not two deliveries
    assert inbox.next(0.0) is None and inbox.rx_copies == 1
    inbox.file_rx(rx(1, 1))
    step = inbox.next(0.0)
    assert isinstance(step, lockstep.TickInputs) and [m.seq for m in step.rx] == [0, 1]


def test_lockstep_an_rx_due_at_a_tick_already_run_is_a_copy() -> None:
    inbox = inbox_of()
    inbox.file_rx(rx(0, 0))
    run_tick(inbox, 0, expect={0: 1})
    inbox.file_rx(rx(0, 0))  # re-sent after tick 0 ran
    assert inbox.rx_copies == 1
    assert run_tick(inbox, 1).rx == []  # it did not join tick 1


def test_realtime_a_late_rx_joins_the_next_tick_and_nothing_waits_for_rx() -> None:
    inbox = inbox_of(realtime=True)
    assert run_tick(inbox, 0, expect={0: 3}).rx == []  # realtime: takes what has arrived
    late = rx(0, 0)
    inbox.file_rx(late)
    assert inbox.rx_copies == 0
    assert run_tick(inbox, 1).rx == [late]


def test_the_world_resending_an_answered_tick_gets_resend() -> None:
    inbox = inbox_of()
    run_tick(inbox, 0)
    inbox.file_tick(tick(0))  # as if our answer had been lost
    assert inbox.next(0.0) == RESEND and inbox.resent == 1
    assert inbox.next(0.0) is None  # once per re-send
    inbox.file_tick(tick(0))
    inbox.file_tick(tick(0))
    assert inbox.next(0.0) == RESEND and inbox.next(0.0) is None and inbox.resent == 2


def test_a_resend_arriving_before_the_answer_is_kept_is_not_answered() -> None:
    # the tick is being computed: its answer is not there yet, the first copy will do
    inbox = inbox_of()
    run_tick(inbox, 0)
    inbox.file_pose(1, state(0))
    inbox.file_tick(tick(1))
    assert isinstance(inbox.next(0.0), lockstep.TickInputs)
    inbox.file_tick(tick(1))
    answer(inbox, 1)
    assert inbox.next(0.0) is None and inbox.resent == 0


def test_a_newer_tick_goes_before_a_resend_and_cancels_it() -> None:
    inbox = inbox_of()
    run_tick(inbox, 0)
    inbox.file_tick(tick(0))
    inbox.file_pose(1, state(0))
    inbox.file_tick(tick(1))
    step = inbox.next(0.0)
    assert isinstance(step, lockstep.TickInputs) and step.tick.k == 1
    assert inbox.next(0.0) is None and inbox.resent == 0


def test_a_tick_the_uav_is_not_part_of_is_skipped() -> None:
    inbox = inbox_of()
    inbox.file_tick(tick(0, agents=(1,)))  # not yet joined (or lost)
    inbox.file_pose(1, state(0))
    inbox.file_tick(tick(1, agents=(0, 1)))
    step = inbox.next(0.0)
    assert isinstance(step, lockstep.TickInputs) and step.tick.k == 1
    inbox.file_tick(tick(2, agents=(1,)))
    assert inbox.next(0.0) is None and inbox.done == 2  # skipped: nothing to send
    inbox.file_tick(tick(2, agents=(1,)))
    assert inbox.next(0.0) is None  # a re-send of a skipped tick asks for nothing


def test_old_and_foreign_messages_are_not_filed() -> None:
    inbox = inbox_of()
    run_tick(inbox, 0)
    inbox.file_tick(tick(1, run="other"))
    inbox.file_pose(1, state(1))
    inbox.file_pose(0, state(0))  # a tick already run
    inbox.file_scan(scan(0))
    inbox.file_rx(rx(1, 0, dst=1))
    assert inbox.ticks == {} and inbox.poses == {} and inbox.scans == {}
    assert inbox.drops == {"misaddressed": 1} and not inbox.rx


def test_what_a_tick_took_is_forgotten_with_everything_older() -> None:
    inbox = inbox_of()
    inbox.file_pose(0, state(0))
    inbox.file_pose(1, state(0))
    inbox.file_tick(tick(1))
    inbox.file_rx(rx(1, 0))
    run_tick(inbox, 1, expect={0: 1})
    assert not inbox.ticks and not inbox.poses and not inbox.rx


def test_the_tick_that_ends_the_run_is_not_run() -> None:
    # the world publishes it, then Stop: whether the agent ran it (and logged it) before the
    # Stop arrived was a race; its log now ends at the last tick run, whatever comes first
    inbox = inbox_of()
    run_tick(inbox, 0)
    inbox.file_pose(1, state(0))
    inbox.file_tick(wire.Tick(run=RUN, k=1, t=0.1, agents=[0], sensed=[], expect={},
                              stop=True))
    assert inbox.next(0.0) is None and inbox.done == 0
    inbox.file_stop("goal")
    assert inbox.next(0.0) == STOP and inbox.done == 0


def test_stop_signal_and_a_lost_world_stop_the_agent() -> None:
    inbox = inbox_of()
    assert inbox.next(0.0, signalled=True) == STOP and inbox.stop_reason == "signal"
    inbox = inbox_of()
    inbox.file_stop("goal")
    assert inbox.next(0.0) == STOP and inbox.stop_reason == "goal"
    inbox = inbox_of()
    inbox.file_world_token(True, 10.0)
    inbox.file_world_token(False, 11.0)
    assert inbox.next(11.0 + WORLD_GONE_GRACE) is None  # Stop may still come
    assert inbox.next(11.1 + WORLD_GONE_GRACE) == STOP and inbox.stop_reason == WORLD_GONE


def test_no_tick_runs_before_the_worlds_box_is_here_and_the_first_box_stays() -> None:
    inbox = AgentInbox(0, RUN)
    inbox.file_pose(0, state(0))
    inbox.file_tick(tick(0))
    assert inbox.next(0.0) is None
    inbox.file_info(INFO)
    inbox.file_info(wire.WorldInfo(name="other", box_min=(1.0, 1.0, 1.0),
                                   box_max=(2.0, 2.0, 2.0)))
    step = inbox.next(0.0)
    assert isinstance(step, lockstep.TickInputs) and inbox.info is INFO


def test_the_box_reaches_the_agent_bit_identical() -> None:
    awkward = (0.1 + 0.2, -20.000000000000004, 61.2)
    info = wire.WorldInfo(name="x", box_min=awkward, box_max=(1e-300, 5e300, 3.2))
    got = wire.decode(wire.encode(info), wire.WorldInfo)
    assert np.asarray(got.box_min).tobytes() == np.asarray(awkward).tobytes()
    assert got.box_max == info.box_max


def test_world_watch_is_lost_only_after_the_grace_and_only_once_seen() -> None:
    watch = WorldWatch()
    watch.on_token(False, 0.0)  # never seen: a late start, not a loss
    assert not watch.lost(100.0)
    watch.on_token(True, 1.0)
    watch.on_token(False, 2.0)
    assert not watch.lost(2.0 + WORLD_GONE_GRACE) and watch.lost(2.01 + WORLD_GONE_GRACE)
    watch.on_token(True, 3.0)  # back
    assert not watch.lost(100.0)


# --------------------------------------------------------------------------- world gate


def gate(agents: int = 2, *, netem: bool = True, realtime: float = 0.0,
         netem_timeout: float = 30.0) -> WorldGate:
    run = RunSettings(agents=agents, realtime=realtime, hung_timeout=5.0, liveness_timeout=3.0,
                      netem_timeout=netem_timeout)
    g = WorldGate(run, netem=netem)
    for i in range(agents):
        g.on_token("agent", str(i), True, 0.0)
    g.on_token("netem", "0", True, 0.0)
    g.start(0.0)
    g.take()  # the WorldInfo for each agent
    return g


def cmd(g: WorldGate, uav: int, k: int, now: float) -> None:
    g.on_cmd(uav, k, np.full((1, 3), float(uav)), now)


def test_start_waits_for_every_agent_and_netem_and_tokens_before_it_decide_nothing() -> None:
    g = WorldGate(RunSettings(agents=2))
    assert g.missing() == ["agent/0", "agent/1", "netem/0"]
    g.on_token("agent", "1", True, 0.0)
    g.on_token("agent", "1", False, 0.0)  # gone before the start: not a loss
    g.on_token("agent", "0", True, 0.0)
    assert g.missing() == ["agent/1", "netem/0"] and g.take() == [Inform(), Inform()]
    assert WorldGate(RunSettings(agents=1), netem=False).missing() == ["agent/0"]


def test_a_tick_is_ready_with_every_live_agents_cmd_and_netems_done() -> None:
    g = gate()
    w = g.begin(0, 0.0)
    cmd(g, 0, 0, 0.1)
    cmd(g, 1, 1, 0.1)  # another tick's
    g.on_done(wire.NetDone(k=1, due={}))  # another tick's
    assert g.waiting(0.2) and w.pending == {1}
    cmd(g, 1, 0, 0.3)
    assert g.waiting(0.3)  # NetDone still due
    g.on_done(wire.NetDone(k=0, due={0: 1}))
    assert not g.waiting(0.4) and w.done is not None and w.done.due == {0: 1}
    assert sorted(w.cmds) == [0, 1] and w.cmds[1][0, 0] == 1.0
    assert g.take() == []


def test_the_world_informs_every_agent_that_comes_up_before_or_after_the_start() -> None:
    g = WorldGate(RunSettings(agents=2))
    g.on_token("agent", "0", True, 0.0)
    g.on_token("netem", "0", True, 0.0)
    g.on_token("agent", "7", True, 0.0)  # not an agent of this run
    assert g.take() == [Inform()]
    g.on_token("agent", "1", True, 0.0)
    g.start(0.0)
    g.begin(0, 0.0)
    g.on_token("agent", "1", False, 1.0)
    g.on_token("agent", "1", True, 2.0)  # a rejoining agent needs the box too
    assert g.take() == [Inform(), Lose(1, "liveliness token gone"), Inform(), Rejoin(1)]


def test_without_netem_no_netdone_is_awaited() -> None:
    g = gate(1, netem=False)
    g.begin(0, 0.0)
    cmd(g, 0, 0, 0.1)
    assert not g.waiting(0.1)


def test_a_quiet_tick_is_resent_after_resend_after_and_again_after_as_long() -> None:
    g = gate()
    g.begin(0, 0.0)
    g.quiet(RESEND_AFTER)
    assert g.take() == []
    g.heard(1.0)  # something arrived: the silence starts again
    g.quiet(1.0 + RESEND_AFTER)
    assert g.take() == []
    g.quiet(1.01 + RESEND_AFTER)
    assert g.take() == [Resend()]
    g.quiet(1.02 + RESEND_AFTER)
    assert g.take() == []
    g.quiet(1.02 + 2 * RESEND_AFTER)
    assert g.take() == [Resend()]


def test_lockstep_an_agent_that_leaves_a_tick_unanswered_past_hung_timeout_is_lost() -> None:
    g = gate()
    w = g.begin(0, 0.0)
    cmd(g, 0, 0, 1.0)
    g.on_done(wire.NetDone(k=0, due={}))
    g.lose_hung(5.0)
    assert g.take() == []
    g.lose_hung(5.01)
    [lose] = g.take()
    assert isinstance(lose, Lose) and lose.uav == 1 and "(hung)" in lose.why
    assert w.pending == set() and g.agents == [0]
    assert not g.waiting(5.1)
    assert g.begin(1, 5.2).pending == {0}


def test_a_survivor_is_not_charged_the_time_the_world_waited_for_a_hung_peer() -> None:
    # The flake of test_a_hung_agent_is_lost_after_hung_timeout_and_the_run_goes_on: UAV 0
    # answers tick 0 at once, the world waits for the hung UAV 1 until it is lost, then tick
    # 1 begins; UAV 0 takes 4 s (a loaded machine) to answer it. It left tick 1 unanswered
    # for 4 s, under hung_timeout: it must not be lost for the 5 s the world spent on UAV 1.
    g = gate()
    g.begin(0, 0.0)
    cmd(g, 0, 0, 0.1)
    g.lose_hung(5.01)
    assert [type(d) for d in g.take()] == [Lose, Republish]
    g.on_done(wire.NetDone(k=0, due={}))
    assert not g.waiting(5.1)
    g.begin(1, 5.2)
    g.lose_hung(9.2)
    assert g.take() == []
    cmd(g, 0, 1, 9.2)
    assert g.waiting(9.3) and g.wait is not None and g.wait.pending == set()  # NetDone due


def test_a_tick_restarts_the_hung_clock_but_a_later_command_counts_too() -> None:
    g = gate(1)
    g.begin(0, 0.0)
    g.on_done(wire.NetDone(k=0, due={}))
    g.on_cmd(0, -1, np.zeros((0, 3)), 2.0)  # an old tick's answer, sent again
    g.lose_hung(6.5)  # 6.5 s since the tick began, 4.5 s since it was heard
    assert g.take() == []
    g.lose_hung(7.01)
    assert [type(d) for d in g.take()] == [Lose]


def test_losing_a_hung_agent_while_netem_waits_for_its_tx_republishes_the_tick() -> None:
    # netem waits for every live agent's Tx, and a hung agent's token stands: without a
    # tick that marks it lost, netem (and so the world) would wait for it for ever
    g = gate()
    g.begin(0, 0.0)
    cmd(g, 0, 0, 0.1)
    g.lose_hung(5.01)
    assert g.take() == [Lose(1, "no command for more than run.hung_timeout = 5 s (hung)"),
                        Republish()]
    g = gate()
    g.begin(0, 0.0)
    cmd(g, 0, 0, 0.1)
    g.on_done(wire.NetDone(k=0, due={}))  # netem had its Tx: nothing to tell it
    g.lose_hung(5.01)
    assert [type(d) for d in g.take()] == [Lose]


def test_realtime_past_the_deadline_a_silent_agent_is_lost_and_a_late_one_skipped() -> None:
    g = gate(3, realtime=1.0)
    g.begin(0, 0.0)
    cmd(g, 0, 0, 0.05)
    g.on_cmd(1, -1, np.zeros((0, 3)), 2.0)  # heard lately (an old tick's command)
    g.past_deadline(3.5)
    assert g.take() == [Skip(1), Lose(2, "silent for more than 3 s")]
    assert g.agents == [0, 1]


def test_a_token_gone_loses_the_agent_at_once_and_a_token_back_rejoins_it_next_tick() -> None:
    g = gate()
    w = g.begin(0, 0.0)
    g.on_token("agent", "1", False, 1.0)
    assert g.take() == [Lose(1, "liveliness token gone")] and w.pending == {0}
    g.on_token("agent", "1", False, 1.1)  # already lost: nothing more
    g.on_token("agent", "1", True, 2.0)
    assert g.take() == [Inform(), Rejoin(1)] and g.agents == [0, 1]
    assert w.pending == {0}  # not this tick: from the next one on
    g.on_token("agent", "1", True, 2.1)
    assert g.take() == [Inform()]  # already back: only the box again
    assert g.begin(1, 3.0).pending == {0, 1}
    g.lose_hung(3.0 + 5.0)  # asked at 3.0: neither has left tick 1 unanswered for 5 s
    assert g.take() == []


def test_lockstep_netem_lost_pauses_until_it_is_back() -> None:
    g = gate(1)
    w = g.begin(0, 0.0)
    g.on_token("netem", "0", False, 1.0)
    [lost] = g.take()
    assert lost == NetemEvent("netem_lost", "netem's liveliness token is gone: waiting up to "
                                            "30 s for it to come back")
    assert g.netem == "waiting" and not w.need_done  # it will never send this tick's NetDone
    cmd(g, 0, 0, 1.5)
    assert g.waiting(2.0) and g.take() == []  # paused
    assert g.waiting(1.0 + WAIT_NOTICE_EVERY) and g.take() == [NetemNotice(30.0 - 5.0)]
    assert g.waiting(1.1 + WAIT_NOTICE_EVERY) and g.take() == []
    g.on_token("netem", "0", True, 7.0)
    assert g.take() == [NetemEvent("netem_back", "netem is back: relaying from the next tick")]
    assert not g.waiting(7.0) and g.netem == "live"
    assert not w.need_done  # the tick it came back in has no NetDone
    assert g.begin(1, 7.1).need_done


def test_lockstep_netem_not_back_within_netem_timeout_is_gone_and_the_run_goes_on() -> None:
    g = gate(1)
    g.begin(0, 0.0)
    cmd(g, 0, 0, 0.5)
    g.on_token("netem", "0", False, 1.0)
    g.take()
    assert g.waiting(30.9)
    g.take()
    assert not g.waiting(31.0) and g.netem == "gone"
    [timeout] = g.take()
    assert isinstance(timeout, NetemEvent) and timeout.event == "netem_timeout"
    assert not g.begin(1, 31.1).need_done  # no NetDone while it is gone
    g.on_token("netem", "0", True, 40.0)
    assert g.take() == [NetemEvent("netem_back", "netem is back: relaying from the next tick")]
    assert g.begin(2, 40.1).need_done


def test_realtime_or_zero_netem_timeout_carries_on_at_once_without_netem() -> None:
    for g in (gate(1, realtime=1.0), gate(1, netem_timeout=0.0)):
        g.begin(0, 0.0)
        cmd(g, 0, 0, 0.5)
        g.on_token("netem", "0", False, 1.0)
        [lost] = g.take()
        assert isinstance(lost, NetemEvent) and "carrying on without deliveries" in lost.detail
        assert g.netem == "gone"
        assert not g.waiting(1.0)


def test_without_netem_its_token_changes_nothing() -> None:
    g = gate(1, netem=False)
    g.begin(0, 0.0)
    g.on_token("netem", "0", False, 1.0)
    assert g.take() == [] and g.netem == "off"
