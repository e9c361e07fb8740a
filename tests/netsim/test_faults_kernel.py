"""Kernel faults (issue 13): clock steps and frequency steps, crashes, channel windows."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from netsim import Application, Channel, Clock, ConstantDelay, Drift, Message, StaticTopology, World
from netsim.faults import (
    Blackout,
    ClockStep,
    Crash,
    DelaySpike,
    FrequencyStep,
    LossBurst,
    Window,
    schedule,
)
from netsim.loss import BernoulliLoss
from netsim.validate import ConfigError

DRIFTS = [None, Drift(step_std_ppm=2.0, change_interval_s=0.7, bounds_ppm=(-80, 80))]


def faulty_clock(drift: Drift | None, at: float, offset: float, slew: float | None, ppm: float) -> Clock:
    clock = Clock(30.0, 0.25, drift=drift, seed=7)
    clock.step(at, offset, slew_ppm=slew)
    clock.frequency_step(at + 1.3, ppm)
    return clock


# -- clocks -----------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    t=st.floats(0, 60),
    at=st.floats(0.01, 30),  # a fault at 0 redefines segment 0 (which also extends to t < 0)
    offset=st.floats(0, 5),
    slew=st.one_of(st.none(), st.floats(10, 1e4)),
    ppm=st.floats(-500, 500),
    drifting=st.booleans(),
)
def test_local_and_to_global_are_inverses_across_faults(
    t: float, at: float, offset: float, slew: float | None, ppm: float, drifting: bool
) -> None:
    clock = faulty_clock(DRIFTS[drifting], at, offset, slew, ppm)
    assert clock.to_global(clock.local(t)) == pytest.approx(t, rel=1e-12, abs=1e-12)
    tau = 0.25 + 1.1 * t  # a reading: either shown by the clock or skipped by the forward jump
    back = clock.to_global(tau)
    if slew is None and clock.local(at) - offset <= tau < clock.local(at):
        assert back == at  # skipped: the first instant the counter reads at least tau
    else:
        assert clock.local(back) == pytest.approx(tau, rel=1e-12, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(t=st.floats(0, 40), at=st.floats(0.01, 20), offset=st.floats(-5, -1e-3), drifting=st.booleans())
def test_a_backward_step_reads_again_and_after_s_picks_the_reading_to_come(
    t: float, at: float, offset: float, drifting: bool
) -> None:
    clock = Clock(-20.0, 1.0, drift=DRIFTS[drifting], seed=3)
    clock.step(at, offset)
    assert clock.to_global(clock.local(t), after_s=t) == pytest.approx(t, rel=1e-12, abs=1e-12)
    first = clock.to_global(clock.local(t))
    assert first <= t + 1e-12 and clock.local(first) == pytest.approx(clock.local(t), abs=1e-12)


@pytest.mark.parametrize("drift", DRIFTS)
def test_time_error_jumps_by_offset_and_its_slope_changes_by_ppm(drift: Drift | None) -> None:
    at, offset, f_at, ppm = 3.21, 0.0375, 7.5, 42.0
    plain = Clock(25.0, 0.5, drift=drift, seed=5)
    clock = Clock(25.0, 0.5, drift=drift, seed=5)
    clock.step(at, offset)
    clock.frequency_step(f_at, ppm)
    for t in np.linspace(0, 20, 2001):
        extra = offset * (t >= at) + ppm * 1e-6 * max(t - f_at, 0.0)
        assert (clock.local(t) - t) - (plain.local(t) - t) == pytest.approx(extra, abs=1e-12)
        assert clock.skew_at(t) - plain.skew_at(t) == pytest.approx(ppm * 1e-6 * (t >= f_at), abs=1e-12)
    eps = 1e-7  # the jump of the time error τ(t) − t at the step, its continuous part removed
    e0, e1 = clock.local(at - eps) - (at - eps), clock.local(at) - at
    assert e1 - e0 - (clock.skew_at(at - eps) - 1) * eps == pytest.approx(offset, abs=1e-12)


@pytest.mark.parametrize("drift", DRIFTS)
@pytest.mark.parametrize("offset", [0.02, -0.02])
def test_a_slew_is_monotone_and_absorbs_the_offset(drift: Drift | None, offset: float) -> None:
    at, slew_ppm = 1.0, 500.0
    plain = Clock(10.0, 0.0, drift=drift, seed=2)
    clock = Clock(10.0, 0.0, drift=drift, seed=2)
    clock.step(at, offset, slew_ppm=slew_ppm)
    end = at + abs(offset) / (slew_ppm * 1e-6)  # 40 s
    times = np.linspace(0, end + 20, 5001)
    readings = np.array([clock.local(t) for t in times])
    assert (np.diff(readings) > 0).all()
    gap = readings - np.array([plain.local(t) for t in times])
    inside = (times > at) & (times < end)
    np.testing.assert_allclose(gap[times <= at], 0.0, atol=1e-12)
    np.testing.assert_allclose(
        gap[inside], np.sign(offset) * slew_ppm * 1e-6 * (times[inside] - at), atol=1e-12
    )
    np.testing.assert_allclose(gap[times >= end], offset, atol=1e-12)


def test_clock_defining_values_are_read_only() -> None:
    clock = Clock(20.0, 0.5)
    for name in ("alpha", "beta", "skew_ppm", "offset_s"):
        with pytest.raises(AttributeError):
            setattr(clock, name, 1.0)
    assert clock.to_global(clock.local(1.0)) == 1.0
    assert clock.read(1.0) == clock.local(1.0) == clock.alpha * 1.0 + clock.beta


def test_a_step_in_the_past_is_refused_in_one_line() -> None:
    world = World([Clock()], StaticTopology(1, []))
    world.run(5.0)
    clock = world.nodes[0].clock
    for call in (lambda: clock.step(3.0, 0.1), lambda: clock.frequency_step(4.999, 1.0)):
        with pytest.raises(ConfigError, match=r"^at_s = .* is in the past") as err:
            call()
        assert "\n" not in str(err.value)
    clock.step(5.0, 0.1)  # now is not the past


@pytest.mark.parametrize("offset", [0.5, -0.5])
@pytest.mark.parametrize("drift", DRIFTS)
def test_pending_timers_fire_when_the_new_law_reaches_their_target(
    offset: float, drift: Drift | None
) -> None:
    clock = Clock(50.0, 1.0, drift=drift, seed=1)
    world = World([clock], StaticTopology(1, []))
    node = world.nodes[0]
    fired: list[tuple[float, float]] = []
    targets = [2.0, 4.0, 6.0, 8.0]
    for tau in targets:
        node.at_local(tau, lambda tau=tau: fired.append((tau, world.now)))
    ticks: list[float] = []
    node.every_local(0.5, lambda: ticks.append(clock.local(world.now)))
    world.run(1.0)
    clock.step(3.0, offset)  # registered at t = 1, after the timers
    world.run(12.0)
    assert [f[0] for f in fired] == targets
    for tau, t in fired:
        assert clock.local(t) == pytest.approx(tau, abs=1e-12)
        assert clock.to_global(tau, after_s=min(t, 1.0)) == pytest.approx(t, abs=1e-12)
    # the periodic timer reads first + k·P each time (a forward jump fires a tick at the step once)
    expected = [1.0 + 0.5 * k for k in range(1, len(ticks) + 1)]
    if offset > 0:
        assert set(np.round(ticks, 9)) - set(np.round(expected, 9)) <= {round(clock.local(3.0), 9)}
    else:
        np.testing.assert_allclose(ticks, expected, atol=1e-12)


@pytest.mark.parametrize("before_world", [False, True])
@pytest.mark.parametrize("drift", DRIFTS)
def test_a_forward_step_past_periods_fires_once_and_keeps_the_grid(
    drift: Drift | None, before_world: bool
) -> None:
    """A step of 30.5 periods (registered during the run, or on the clock before the world
    exists): one firing at the step, none of the 30 skipped ones, then first + kP again
    (before the fix the 30 skipped periods fired back to back at the step)."""
    clock = Clock(50.0, 1.0, drift=drift, seed=1)
    if before_world:
        clock.step(6.25, 30.5)
    world = World([clock], StaticTopology(1, []))
    node = world.nodes[0]
    fired: list[tuple[float, float]] = []  # (global time, counter)
    node.every_local(1.0, lambda: fired.append((world.now, clock.local(world.now))), first_local_s=2.0)
    world.run(5.5)
    if not before_world:
        clock.step(6.25, 30.5)  # the counter jumps from ≈ 7.25 to ≈ 37.75: targets 8 … 37 skipped
    world.run(12.0)
    at_step = [t for t, _ in fired if t == 6.25]
    assert len(at_step) == 1
    counters = [tau for t, tau in fired if t != 6.25]
    expected = [2.0, 3.0, 4.0, 5.0, 6.0, 7.0] + [38.0 + k for k in range(len(counters) - 6)]
    # a timer fires where the clock's inverse puts its target: the reading then is the target up
    # to that round trip's rounding (≈ 1e-14 s at 40 s); 1e-9 s is far below a period's 1 s
    np.testing.assert_allclose(counters, expected, atol=1e-9)
    assert counters[-1] > 42.0  # the grid went on after the step


@pytest.mark.parametrize("offset, after", [(15.0, [50.0, 60.0]), (25.0, [60.0, 70.0]), (5.0, [40.0, 50.0])])
def test_a_step_onto_a_target_fires_once_for_every_target_it_reaches(
    offset: float, after: list[float]
) -> None:
    """Counter 25 at t = 25 on a 10 s grid: +15 lands on 40, +25 on 50 (both skip 30), +5 on 30
    (skips nothing): one firing at the step, reading the new counter, then the next grid point."""
    clock = Clock()
    world = World([clock], StaticTopology(1, []))
    fired: list[tuple[float, float]] = []
    world.nodes[0].every_local(10.0, lambda: fired.append((world.now, clock.local(world.now))))
    clock.step(25.0, offset)
    world.run(25.0 + after[-1] - (25.0 + offset) + 0.5)
    assert fired == [(10.0, 10.0), (20.0, 20.0), (25.0, 25.0 + offset)] + [
        (tau - offset, tau) for tau in after
    ]


def test_a_period_below_the_resolution_fires_as_before_without_a_step() -> None:
    """P = 0.3 s on a 1 s tick: targets 0.3, 0.6, 0.9 fire at the tick 1, 1.2 … 1.8 at 2, and so
    on — ten firings in 3 s, no step, nothing skipped."""
    clock = Clock(resolution_s=1.0)
    world = World([clock], StaticTopology(1, []))
    fired: list[float] = []
    world.nodes[0].every_local(0.3, lambda: fired.append(world.now), first_local_s=0.3)
    world.run(3.01)
    assert fired == [1.0] * 3 + [2.0] * 3 + [3.0] * 4


def test_bad_clock_faults_name_the_field() -> None:
    clock = Clock()
    cases = [
        (lambda: clock.step(-1.0, 0.1), "at_s must be >= 0"),
        (lambda: clock.step(1.0, math.nan), "offset_s must be finite"),
        (lambda: clock.step(1.0, 0.1, slew_ppm=0.0), "slew_ppm must be > 0"),
        (lambda: clock.frequency_step(1.0, 2e5), "ppm must lie within"),
    ]
    for call, message in cases:
        with pytest.raises(ConfigError, match=message) as err:
            call()
        assert "\n" not in str(err.value)


# -- crashes ----------------------------------------------------------------------------------
class Pinger(Application):
    """Broadcasts a ping every 0.1 s of its clock; logs its timer firings and receptions."""

    kinds = ("ping",)
    made = 0

    def __init__(self, log: list, world: list) -> None:
        self.log, self.world = log, world
        self.count = 0
        Pinger.made += 1
        self.instance = Pinger.made

    def start(self) -> None:
        self.log.append(("start", self.node.id, self.world[0].now, self.instance))
        self.node.every_local(0.1, self.tick, first_local_s=self.node.clock.local(self.world[0].now) + 0.01)

    def tick(self) -> None:
        self.count += 1
        self.log.append(("tick", self.node.id, self.world[0].now, self.count))
        self.node.broadcast("ping", self.count)

    def on_message(self, message: Message, rx_local_s: float) -> None:
        self.log.append(("rx", self.node.id, self.world[0].now, message.src))


def crash_world(delay_s: float = 0.004) -> tuple[World, list]:
    log: list = []
    ref: list = []
    world = World(
        [Clock(0.0, 0.0), Clock(40.0, 0.3), Clock(-30.0, 0.0)],
        StaticTopology(3, [(0, 1), (1, 2)]),
        Channel(ConstantDelay(delay_s), seed=1),
    )
    ref.append(world)
    for u in range(3):
        world.attach(u, Pinger(log, ref))
    world.nodes[1].rebuild = lambda: [Pinger(log, ref)]
    return world, log


def test_a_crashed_node_is_silent_deaf_and_comes_back_fresh() -> None:
    world, log = crash_world()
    start, end = 2.012, 5.0  # node 0 pings at 2.01: in flight to node 1 at the crash
    old_app = world.nodes[1].apps[0]
    schedule(world, [Crash(at_s=start, duration_s=end - start, node=1)])
    world.run(8.0)
    m = world.trace.to_frame("messages")
    inside_send = (m.t_send >= start) & (m.t_send < end)
    assert not (inside_send & (m.src == 1)).any()  # sent nothing
    to1 = m[m.dst == 1]
    assert not ((to1.t_recv >= start) & (to1.t_recv < end)).any()  # received nothing
    # every message sent to it while down, or in flight at the crash, is lost with cause down
    in_flight = (to1.t_send >= start - 0.004) & (to1.t_send < end)
    assert (to1[in_flight].cause == "down").all() and to1[in_flight].lost.all()
    assert in_flight.sum() > 40 and (to1[~in_flight].cause == "").all()
    assert ((to1.t_send < start) & (to1.cause == "down")).sum() == 2  # in flight from 0 and 2
    assert ((m.cause == "") == ~m.lost).all()
    events = [e for e in log if e[1] == 1]
    assert not any(start <= e[2] < end for e in events if e[0] in ("tick", "rx"))
    # after recovery: a fresh instance (its counter restarted), started at the recovery
    node = world.nodes[1]
    assert len(node.apps) == 1 and node.apps[0] is not old_app and node.up
    starts = [e for e in events if e[0] == "start"]
    assert [s[2] for s in starts] == [0.0, end] and starts[1][3] != starts[0][3]
    first_tick_after = next(e for e in events if e[0] == "tick" and e[2] >= end)
    assert first_tick_after[3] == 1
    assert any(e[0] == "rx" and e[2] > end for e in events)
    # the other nodes carried on
    assert any(e[0] == "tick" and e[1] == 0 and start <= e[2] < end for e in log)
    assert node.dropped_down == 0  # planned: nothing reached it while down


def test_an_unplanned_crash_drops_timers_and_in_flight_messages() -> None:
    world, log = crash_world(delay_s=0.03)
    node = world.nodes[1]
    world.run(1.02)  # node 0 ticked at 1.01: its ping to 1 is in flight until 1.04
    node.crash()
    world.run(2.0)
    assert node.apps == [] and not node._timers and node.dropped_down >= 1
    assert not any(e[1] == 1 and e[2] > 1.02 for e in log)
    m = world.trace.to_frame("messages")
    assert not (m.src == 1)[m.t_send > 1.02].any()
    assert (m[(m.dst == 1) & (m.t_send > 1.02)].cause == "down").all()
    with pytest.raises(ConfigError, match="already down"):
        node.crash()
    node.rebuild = None
    with pytest.raises(ConfigError, match="needs node.rebuild"):
        node.recover()


def test_a_recovering_crash_needs_a_rebuild() -> None:
    world, _ = crash_world()
    with pytest.raises(ConfigError, match="no rebuild"):
        schedule(world, [Crash(at_s=1.0, duration_s=1.0, node=0)])
    schedule(world, [Crash(at_s=1.0, node=0)])  # for good: no rebuild needed
    world.run(3.0)
    assert not world.nodes[0].up


# -- channel windows ----------------------------------------------------------------------------
def star_world(
    loss: BernoulliLoss | None, windows: list, *, delay_s: float = 1e-3, seed: int = 4
) -> pd.DataFrame:
    """Node 0 broadcasts every 10 ms to 1, 2 and 3 for 40 s; the messages table."""
    world = World(
        [Clock() for _ in range(4)],
        StaticTopology(4, [(0, 1), (0, 2), (0, 3)]),
        Channel(ConstantDelay(delay_s), loss, seed=seed),
    )
    schedule(world, windows)
    world.nodes[0].every_local(0.01, lambda: world.nodes[0].broadcast("ping"))
    world.run(40.0)
    return world.trace.to_frame("messages")


W0, W1 = 10.0, 25.0  # the window


def inside(m: pd.DataFrame) -> pd.Series:
    return (m.t_send >= W0) & (m.t_send < W1)


def test_blackout_loses_everything_on_the_affected_links_only() -> None:
    m = star_world(None, [Blackout(at_s=W0, duration_s=W1 - W0, nodes=[1])])
    hit = inside(m) & (m.dst == 1)
    assert hit.sum() >= 1499 and m[hit].lost.all() and (m[hit].cause == "blackout").all()
    assert not m[~hit].lost.any()  # no base loss: exactly nothing else is lost


@pytest.mark.parametrize("fault", ["blackout", "loss_burst"])
def test_windows_leave_the_base_model_untouched_outside(fault: str) -> None:
    p = 0.3
    spec = (
        Blackout(at_s=W0, duration_s=W1 - W0, nodes=[2])
        if fault == "blackout"
        else LossBurst(at_s=W0, duration_s=W1 - W0, p=0.8, nodes=[2])
    )
    base = star_world(BernoulliLoss(p), [])
    m = star_world(BernoulliLoss(p), [spec])
    keep = ~(inside(m) & (m.dst == 2))
    # common random numbers: outside the window (and on the other links) the very same draws
    pd.testing.assert_frame_equal(
        m[keep].drop(columns="cause").reset_index(drop=True),
        base[keep].drop(columns="cause").reset_index(drop=True),
    )
    out = m[keep]
    n = len(out)
    assert abs(out.lost.mean() - p) < 4 * math.sqrt(p * (1 - p) / n)  # 4 binomial SE


def test_loss_burst_loses_with_probability_p_inside() -> None:
    p = 0.6
    m = star_world(BernoulliLoss(0.1), [LossBurst(at_s=W0, duration_s=W1 - W0, p=p)])
    hit = inside(m)
    n = int(hit.sum())
    assert n >= 3 * 1499
    frac = m[hit].lost.mean()
    assert abs(frac - p) < 4 * math.sqrt(p * (1 - p) / n)  # 4 binomial SE
    assert set(m[hit & m.lost].cause) == {"burst"}
    assert set(m[~hit & m.lost].cause) == {"loss"}
    again = star_world(BernoulliLoss(0.1), [LossBurst(at_s=W0, duration_s=W1 - W0, p=p)])
    pd.testing.assert_frame_equal(m, again)  # reproducible by seed
    other = star_world(BernoulliLoss(0.1), [LossBurst(at_s=W0, duration_s=W1 - W0, p=p)], seed=5)
    assert not m.lost.equals(other.lost)


def test_delay_spike_adds_extra_s_inside_exactly() -> None:
    base_s, extra_s = 1e-3, 0.05
    m = star_world(None, [DelaySpike(at_s=W0, duration_s=W1 - W0, extra_s=extra_s, nodes=[3])])
    assert not m.lost.any()
    hit = inside(m) & (m.dst == 3)
    assert hit.sum() >= 1499
    assert (m[hit].t_recv == m[hit].t_send + (base_s + extra_s)).all()
    assert (m[~hit].t_recv == m[~hit].t_send + base_s).all()


def test_a_permanent_window_and_a_custom_predicate() -> None:
    def far_side(src: int, dst: int, t: float) -> bool:  # what a region test looks like
        return dst >= 2

    m = star_world(None, [Blackout(at_s=W0, region=far_side)])
    late = m.t_send >= W0
    assert m[late & (m.dst >= 2)].lost.all() and not m[~(late & (m.dst >= 2))].lost.any()


def test_the_faults_table() -> None:
    world, _ = crash_world()
    faults = [
        Crash(at_s=1.0, duration_s=2.0, node=1),
        ClockStep(at_s=0.5, node=2, offset_s=0.01),
        ClockStep(at_s=0.5, node=0, offset_s=-0.01, slew_ppm=100.0),
        FrequencyStep(at_s=2.0, node=0, ppm=5.0),
        Blackout(at_s=3.0, duration_s=1.0),
        LossBurst(at_s=3.0, duration_s=1.0, p=0.5, nodes=[0, 2]),
        DelaySpike(at_s=4.0, extra_s=0.1, nodes=[2]),
    ]
    schedule(world, faults)
    world.run(6.0)
    f = world.trace.to_frame("faults")
    assert f.fault.tolist() == list(range(7))
    assert f.kind.astype(str).tolist() == [x.kind for x in faults]
    assert f.node.tolist() == [1, 2, 0, 0, -1, -1, 2]
    np.testing.assert_array_equal(f.t_start, [1.0, 0.5, 0.5, 2.0, 3.0, 3.0, 4.0])
    np.testing.assert_array_equal(f.t_end, [3.0, 0.5, 0.5 + 0.01 / (100.0 * 1e-6), np.nan, 4.0, 4.0, np.nan])
    assert json.loads(f.params[5]) == {"nodes": [0, 2], "p": 0.5}
    assert json.loads(f.params[2]) == {"offset_s": -0.01, "slew_ppm": 100.0}


def test_bad_fault_specs_are_one_line_naming_the_field() -> None:
    cases = [
        (lambda: Crash(at_s=1.0, duration_s=-2.0, node=0), "crash.duration_s must be > 0"),
        (lambda: Blackout(at_s=-1.0), "blackout.at_s must be >= 0"),
        (
            lambda: LossBurst(at_s=1.0, duration_s=1.0, p=1.5),
            r"loss_burst.p must be a probability in \[0, 1\]",
        ),
        (lambda: LossBurst(at_s=1.0, p=-0.1), r"loss_burst.p must be a probability"),
        (lambda: DelaySpike(at_s=1.0, extra_s=-1e-3), "delay_spike.extra_s must be >= 0"),
        (lambda: ClockStep(at_s=1.0, offset_s=0.1, duration_s=1.0), "clock_step.duration_s"),
        (lambda: Blackout(at_s=1.0, nodes=[]), "blackout.nodes must not be empty"),
        (lambda: Window("blackout", 2.0, 1.0), "blackout.end_s must be > start_s"),
        (lambda: Window("flood", 2.0), "window kind must be one of"),
    ]
    for call, message in cases:
        with pytest.raises(ConfigError, match=message) as err:
            call()
        assert "\n" not in str(err.value)
    world, _ = crash_world()
    world.run(2.0)
    with pytest.raises(ConfigError, match=r"faults\[0\] blackout.at_s = 1 s is in the past"):
        schedule(world, [Blackout(at_s=1.0)])
    with pytest.raises(ConfigError, match="node 7 does not exist"):
        schedule(world, [Crash(at_s=3.0, node=7)])
    with pytest.raises(ConfigError, match=r"faults\[0\] must be a fault spec"):
        schedule(world, ["crash"])  # type: ignore[list-item]
