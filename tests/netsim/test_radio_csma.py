"""The CSMA shared medium (netsim.medium, channel.mac = "csma"): hidden terminals collide, carrier
sense defers (exact event order with scripted backoffs), CSMA gives up, half duplex, capture, and the
first frame's collision rate of n contenders against its closed form."""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from typing import Any

import numpy as np
import pytest

from netsim.delay import ConstantDelay
from netsim.radio import Asymmetry, Csma, Radio, first_frame_success
from tests.netsim.radio_helpers import Pinger, radio_world

ZERO = ConstantDelay(0.0)
UNIT, CCA, TURN = 320e-6, 128e-6, 192e-6


def _radio(frame_bytes: int = 40, **csma: float) -> Radio:
    """Software parts 0 and no stamp jitter: every instant below is the MAC's alone."""
    return Radio(
        send=ZERO,
        reception=ZERO,
        receive=ZERO,
        stamp_jitter_s=0.0,
        frame_bytes=frame_bytes,
        csma=Csma(**csma),
    )


class Scripted:
    """A node's backoffs (``netsim.medium.Backoffs``) from a list; keeps each window 2^BE it was asked."""

    def __init__(self, draws: list[int]) -> None:
        self.draws, self.asked = list(draws), []

    def slots(self, be: int) -> int:
        self.asked.append(1 << be)
        value = self.draws.pop(0)
        assert 0 <= value < 1 << be
        return value


def _causes(world) -> dict[tuple[int, int], str]:
    rows = world.trace.to_frame("messages")
    return {(int(r.src), int(r.dst)): str(r.cause) for r in rows.itertuples()}


def test_hidden_terminals_overlapping_at_a_receiver_are_both_lost_there() -> None:
    # 0 — 1 — 2: 0 and 2 do not hear each other; 127-byte frames (4.064 ms) outlast any first
    # backoff difference (≤ 7 slots = 2.24 ms), so the two frames overlap at 1 whatever the draws
    world, path = radio_world(3, [(0, 1), (1, 2)], _radio(127))
    world.attach(0, Pinger([1.0]))
    world.attach(1, Pinger())
    world.attach(2, Pinger([1.0]))
    world.run(2.0)
    assert _causes(world) == {(0, 1): "collision", (2, 1): "collision"}
    (_, _, s0, e0), (_, _, s1, e1) = path.frames
    assert s0 < e1 and s1 < e0  # both were sent: neither sensed the other


def test_in_carrier_sense_range_the_second_defers() -> None:
    world, path = radio_world(3, [(0, 1), (0, 2), (1, 2)], _radio(40))
    world.attach(0, Pinger([1.0]))
    world.attach(1, Pinger([1.0]))
    world.attach(2, Pinger())
    path._mac[0], path._mac[1] = Scripted([0]), Scripted([1, 2, 3])
    world.run(2.0)
    air = 40 * 8 / 250e3
    start0 = 1.0 + CCA + TURN  # backoff 0: CCA clear at 1.000128, on the air 192 µs later
    cca1 = 1.0 + UNIT + CCA  # 1.000448: inside frame 0 → busy, BE 4
    cca2 = cca1 + 2 * UNIT + CCA  # 1.001216: frame 0 ends at 1.0016 → busy, BE 5
    cca3 = cca2 + 3 * UNIT + CCA  # 1.002304: clear
    assert start0 < cca1 and cca2 < start0 + air < cca3 - CCA  # busy, busy, clear
    expected = [(0, 1.0, start0, start0 + air), (1, 1.0, cca3 + TURN, cca3 + TURN + air)]
    assert len(path.frames) == 2
    for got, want in zip(path.frames, expected):
        assert got[0] == want[0] and got[1:] == pytest.approx(want[1:], abs=1e-12)
    assert path._mac[1].asked == [8, 16, 32]  # 2^BE with BE = 3, 4, 5
    assert set(_causes(world).values()) == {""}
    rows = world.trace.to_frame("messages").sort_values(["src", "dst"])
    assert rows.t_recv.to_numpy() == pytest.approx([start0 + air] * 2 + [cca3 + TURN + air] * 2, abs=1e-12)


def test_csma_gives_up_after_max_backoffs_and_the_frame_is_lost_for_all() -> None:
    world, path = radio_world(3, [(0, 1), (0, 2), (1, 2)], _radio(127, max_backoffs=1))
    world.attach(0, Pinger([1.0]))
    world.attach(1, Pinger([1.0]))
    world.attach(2, Pinger())
    path._mac[0], path._mac[1] = Scripted([0]), Scripted([1, 1])  # both assessments inside frame 0
    world.run(2.0)
    assert _causes(world) == {(0, 1): "", (0, 2): "", (1, 0): "access", (1, 2): "access"}
    assert [f[0] for f in path.frames] == [0]


def test_a_transmitting_receiver_hears_nothing_and_a_third_node_hears_a_collision() -> None:
    world, path = radio_world(3, [(0, 1), (0, 2), (1, 2)], _radio(40))
    world.attach(0, Pinger([1.0]))
    world.attach(1, Pinger([1.0]))
    world.attach(2, Pinger())
    path._mac[0], path._mac[1] = Scripted([0]), Scripted([0])  # the same slot: both assess clear
    world.run(2.0)
    assert _causes(world) == {
        (0, 1): "half_duplex",
        (0, 2): "collision",
        (1, 0): "half_duplex",
        (1, 2): "collision",
    }


# receiver 1 at the origin, sender 0 at 10 m, sender 2 at 100 m (hidden from 0)
HIDDEN_AT = np.array([[10.0, 0.0], [0.0, 0.0], [-100.0, 0.0]])


def _hidden_pair_causes(capture_db: float, **world: Any) -> dict[tuple[int, int], str]:
    """0 and 2 (hidden from each other) send 127-byte frames at 1 s; the causes at 1."""
    world_, _ = radio_world(
        3, [(0, 1), (1, 2)], _radio(127, capture_db=capture_db), positions=HIDDEN_AT, **world
    )
    world_.attach(0, Pinger([1.0]))
    world_.attach(1, Pinger())
    world_.attach(2, Pinger([1.0]))
    world_.run(2.0)
    return _causes(world_)


def test_capture_lets_the_much_stronger_frame_through() -> None:
    # SIR 30·log10(10) = 30 dB (the fallback's log-distance power, path_loss_exponent 3)
    assert _hidden_pair_causes(10.0) == {(0, 1): "", (2, 1): "collision"}
    assert _hidden_pair_causes(40.0) == {(0, 1): "collision", (2, 1): "collision"}


def test_capture_under_path_loss_compares_the_links_received_powers() -> None:
    """The same geometry with channel.loss = path_loss at exponent 2 (no shadowing): the links'
    received powers give SIR 20·log10(10) = 20 dB, not the fallback's 30 dB at path_loss_exponent 3.
    At 15 dB the near frame is captured, at 25 dB (which the fallback would pass) it is not."""
    from netsim.pathloss import PathLoss

    loss = PathLoss(exponent=2.0, shadowing_db=0.0)
    assert loss.rssi_dbm(10.0) - loss.rssi_dbm(100.0) == pytest.approx(20.0)
    assert loss.prr(100.0) > 1 - 1e-12  # no frame is lost to the path loss itself
    assert _hidden_pair_causes(15.0, loss=loss) == {(0, 1): "", (2, 1): "collision"}
    assert _hidden_pair_causes(25.0, loss=loss) == {(0, 1): "collision", (2, 1): "collision"}


def test_the_closed_form_is_the_probability_of_a_unique_smallest_backoff() -> None:
    for n, w in ((2, 8), (3, 8), (4, 4)):
        unique = 0
        for draws in itertools.product(range(w), repeat=n):
            unique += draws.count(min(draws)) == 1
        assert first_frame_success(n, w) == pytest.approx(unique / w**n, rel=1e-12)


def test_the_first_frames_collision_rate_of_n_saturated_senders_matches_the_closed_form() -> None:
    n, rounds = 5, 1500
    world, path = radio_world(n, list(itertools.combinations(range(n), 2)), _radio(40))
    times = [float(r + 1) for r in range(rounds)]
    for u in range(n):
        world.attach(u, Pinger(times))  # every node broadcasts at the same instants
    world.run(rounds + 1.0)
    starts: dict[float, list[tuple[float, int]]] = defaultdict(list)
    for src, t_app, t_start, _ in path.frames:
        starts[t_app].append((t_start, src))
    rows = world.trace.to_frame("messages")
    lost = rows.groupby(["t_send", "src"])["lost"].any()
    success = 0
    for t_app, frames in starts.items():
        first = min(frames)[0]
        winners = [src for t, src in frames if t == first]
        ok = len(winners) == 1
        assert ok == (not lost[t_app, winners[0]])  # the rows agree: the first frame delivered iff alone
        success += ok
    assert len(starts) == rounds
    p = first_frame_success(n, 8)  # W = 2^macMinBE = 8: ≈ 0.68 for n = 5
    se = math.sqrt(p * (1 - p) / rounds)
    assert abs(success / rounds - p) <= 5 * se  # binomial SE, 5 of them: a false failure per ~10⁶ runs


@pytest.mark.parametrize("mac", ["none", "csma"])
def test_faults_apply_on_the_radio_path(mac: str) -> None:
    from netsim.faults import Window

    radio = (
        _radio(40) if mac == "csma" else Radio(send=ZERO, reception=ZERO, receive=ZERO, stamp_jitter_s=0.0)
    )
    world, path = radio_world(3, [(0, 1), (1, 2)], radio)
    world.channel.add_window(Window("blackout", 1.5, 2.5))  # the second ping of each sender
    world.channel.add_window(Window("delay_spike", 3.5, 4.5, extra_s=0.25))  # the fourth: late
    world.channel.plan_down(2, 3.01, 3.04)  # node 2 misses node 1's ping
    senders = [
        world.attach(0, Pinger([1.0, 2.0, 3.0, 4.0], dst=1)),
        world.attach(2, Pinger([1.05, 2.05, 3.05, 4.05], dst=1)),
    ]
    receiver = world.attach(1, Pinger([3.02], dst=2))
    world.run(6.0)
    rows = world.trace.to_frame("messages")
    got = {(int(r.src), round(float(r.t_send), 3)): str(r.cause) for r in rows.itertuples()}
    assert got == {
        (0, 1.0): "", (0, 2.0): "blackout", (0, 3.0): "", (0, 4.0): "",
        (2, 1.05): "", (2, 2.05): "blackout", (2, 3.05): "", (2, 4.05): "",
        (1, 3.02): "down",
    }  # fmt: skip
    late = rows[rows.t_send > 3.9]
    assert ((late.t_recv - late.t_send) > 0.25).all()  # the spike delays the delivery
    assert len(receiver.got) == 6 and senders[0].got == []


def _contended(general: bool) -> tuple[Any, Any, list[Pinger]]:
    """7 nodes (a ring with chords: hidden terminals), 20 % loss, the radio's random parts, app
    stamps; broadcasts at shared instants (collisions, busy channels) and unicasts, the budget kept.
    ``general``: every delivery through ``RadioPath._land`` instead of ``_end``'s inlined loop."""
    from netsim.channel import Channel
    from netsim.clock import Clock
    from netsim.loss import BernoulliLoss
    from netsim.medium import RadioPath
    from netsim.topology import StaticTopology
    from netsim.world import World

    n = 7
    edges = [(u, (u + 1) % n) for u in range(n)] + [(0, 3), (1, 5), (2, 6)]
    channel = Channel(ConstantDelay(0.0), BernoulliLoss(0.2), seed=3)
    world = World([Clock(0.0, 0.1 * u) for u in range(n)], StaticTopology(n, edges), channel)
    radio = Radio(csma=Csma(), asymmetry=Asymmetry(("uniform", 0.0, 1e-4)))
    path = RadioPath(channel, radio, 3, budget=True)
    path._plain = not general
    channel.set_radio(path)

    def times(u: int) -> list[float]:  # every other round at a shared instant, the rest staggered
        return [0.5 + 0.25 * k + (0.013 * u if k % 2 else 0.0) for k in range(40)]

    apps = [world.attach(u, Pinger(times(u), dst=None if u % 3 else (u + 1) % n)) for u in range(n)]
    world.run(12.0)
    return world, path, apps


def test_the_inlined_verdict_loop_agrees_with_the_general_path() -> None:
    # _end inlines _land for app stamps without faults or positions: the same rows (bit for bit:
    # the same draws in the same order, the same sums), deliveries and error budget
    fast, fast_path, fast_apps = _contended(general=False)
    slow, slow_path, slow_apps = _contended(general=True)
    rows = fast.trace.to_frame("messages")
    assert rows.equals(slow.trace.to_frame("messages"))
    causes = set(rows.cause.astype(str))
    assert {"", "loss", "collision", "half_duplex"} <= causes  # it reaches the medium's verdicts
    assert [a.got for a in fast_apps] == [a.got for a in slow_apps]
    assert sum(len(a.got) for a in fast_apps) > 200
    assert fast_path.budget() == slow_path.budget()
    assert np.array_equal(np.asarray(fast_path._budget), np.asarray(slow_path._budget))
