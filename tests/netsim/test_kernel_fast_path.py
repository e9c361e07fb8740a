"""The kernel's per-delivery fast path: the messages rows grouped by send (``trace.Sends``),
per-sender broadcast plans, ``new_message`` and the clock's read closures — each against
the plain construction it replaces, to the bit."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from netsim import (
    BROADCAST,
    Application,
    BernoulliLoss,
    Channel,
    Clock,
    ConfigError,
    Drift,
    ExponentialDelay,
    Message,
    StaticTopology,
    Trace,
    World,
    rng,
)
from netsim import trace as tracemod
from netsim.channel import LOST, new_message
from netsim.clock import _BLOCK, _normals
from netsim.delay import ConstantDelay, UniformDelay
from netsim.faults import Window
from netsim.lab.demo import build_demo, random_geometric_points, random_geometric_topology
from netsim.loss import GilbertElliottLoss, NoLoss
from netsim.trace import CAUSES, LOST_AS, SCHEMAS, Table


def _bits(frame: pd.DataFrame) -> dict[str, object]:
    """Every column's exact content: raw float bits (NaN payloads included), categories + codes."""
    out: dict[str, object] = {}
    for name in frame.columns:
        col = frame[name]
        if isinstance(col.dtype, pd.CategoricalDtype):
            out[name] = (list(col.cat.categories), col.cat.codes.tolist())
        else:
            values = col.to_numpy()
            out[name] = (str(values.dtype), values.view(np.uint8).tobytes())
    return out


def test_sends_make_the_rows_one_append_per_row_makes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Random sends (several runs, kinds, every cause, NaN delays, time 0 as an int), chunks of
    7 rows, and plain ``append`` rows in between: the same frame, bit for bit, as a table fed
    one ``append`` per row."""
    monkeypatch.setattr(tracemod, "_CHUNK_ROWS", 7)
    draw = np.random.default_rng(5)
    grouped, plain = Table("messages", SCHEMAS["messages"]), Table("messages", SCHEMAS["messages"])
    sends = grouped.sends()
    assert grouped.sends() is sends  # one per table, whatever the writers
    for i in range(300):
        run, src, kind = int(draw.integers(3)), int(draw.integers(20)), ["beacon", "req", "ack"][i % 3]
        t_send: float = 0 if i == 0 else float(draw.random() * 100)
        dsts = tuple(int(d) for d in draw.choice(20, size=int(draw.integers(1, 5)), replace=False))
        if i % 17 == 5:  # a row appended on its own, between sends
            grouped.append(run, t_send, math.nan, src, dsts[0], kind, True, "range")
            plain.append(run, t_send, math.nan, src, dsts[0], kind, True, "range")
            continue
        sends.heads += (run, t_send, src, kind, dsts)
        for dst in dsts:
            cause = CAUSES[int(draw.integers(len(CAUSES)))] if draw.random() < 0.4 else ""
            if cause:
                sends.rows.append(LOST_AS[cause])
                plain.append(run, t_send, math.nan, src, dst, kind, True, cause)
            else:
                delay = math.nan if i == 7 else float(draw.exponential(1e-3))
                sends.rows.append(delay)
                plain.append(run, t_send, t_send + delay, src, dst, kind, False, "")
        if len(sends.rows) >= sends.limit:
            sends.pack()
    assert len(grouped) == len(plain)
    mine, theirs = grouped.to_frame(), plain.to_frame()
    assert _bits(mine) == _bits(theirs)
    pd.testing.assert_frame_equal(mine, theirs)


def test_a_disabled_grouped_table_drops_everything() -> None:
    off = Trace(record={"messages": False})["messages"]
    sends = off.sends()
    for _ in range(5000):  # emptied now and then: the buffers stay small
        sends.heads += (0, 1.0, 0, "x", (1,))
        sends.rows.append(1e-3)
        if len(sends.rows) >= sends.limit:
            sends.pack()
    assert len(sends.rows) < sends.limit and len(off.to_frame()) == 0
    with pytest.raises(ConfigError, match="needs the messages schema"):
        Trace()["estimates"].sends()


class _Log(Application):
    """Every reception: (global time, src, dst) as the receiving node saw it."""

    kinds = ("beacon", "ping")

    def __init__(self, log: list[tuple[float, int, int]]) -> None:
        self.log = log

    def on_message(self, message: Message, rx_local_s: float) -> None:
        assert rx_local_s == self.node.clock.read(self.node._env.now)
        self.log.append((self.node._env.now, message.src, self.node.id))


def test_delivered_rows_are_the_receptions_and_lost_rows_carry_their_cause() -> None:
    """Broadcasts, in-range and out-of-range unicasts, a blackout and a crash: each delivered
    row is one reception at exactly its t_recv; each lost row says why."""
    n = 6
    topology = StaticTopology(n, [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (0, 2)])
    channel = Channel(ExponentialDelay(1e-3, 1e-4), BernoulliLoss(0.3), seed=4)
    world = World([Clock(10.0 * u, 0.1 * u) for u in range(n)], topology, channel)
    log: list[tuple[float, int, int]] = []
    for node in world.nodes:
        node.attach(_Log(log))
        node.every_local(0.25, lambda node=node: node.broadcast("beacon", 1.0))
        node.every_local(0.4, lambda node=node: node.send((node.id + 2) % n, "ping"))
    world.run(5.0)
    channel.add_window(Window("blackout", 5.0, 6.0))
    channel.add_window(Window("loss_burst", 6.0, 6.5, p=0.5))
    world.run(7.0)
    world.nodes[4].crash()
    world.run(9.0)
    frame = world.trace.to_frame("messages")
    delivered = frame[~frame["lost"] & (frame["t_recv"] <= 9.0)]
    in_flight = (delivered["dst"] == 4) & (delivered["t_send"] < 7.0) & (delivered["t_recv"] >= 7.0)
    assert world.nodes[4].dropped_down == in_flight.sum() > 0  # sent before the crash, lost on arrival
    heard = delivered[~in_flight]
    rows = sorted(zip(heard["t_recv"], heard["src"], heard["dst"], strict=True))
    assert rows == sorted(log)
    assert (frame["lost"] == (frame["cause"] != "")).all()
    lost = frame["lost"]
    assert frame.loc[lost, "t_recv"].isna().all() and frame.loc[~lost, "t_recv"].notna().all()
    causes = set(frame["cause"])
    assert causes == {"", "loss", "range", "blackout", "burst", "down"}
    far = frame[frame["cause"] == "range"]
    assert not any(v in topology.neighbors(u, 0.0) for u, v in zip(far["src"], far["dst"], strict=True))


class _Switching:
    """A topology whose neighbour tuples change at t = 1 s (new tuple objects)."""

    n_nodes = 3

    def neighbors(self, u: int, t: float) -> tuple[int, ...]:
        early = {0: (1,), 1: (0,), 2: ()}
        late = {0: (1, 2), 1: (0,), 2: (0,)}
        return (early if t < 1.0 else late)[u]

    def edges(self, t: float) -> np.ndarray:
        return np.array([[0, 1]] if t < 1.0 else [[0, 1], [0, 2]])


def test_a_broadcast_follows_the_current_neighbours_on_the_same_link_streams() -> None:
    """A broadcast plan is rebuilt when the topology's tuple changes, and a broadcast draws what
    unicasts to the same receivers draw (per-link streams, whatever the caching)."""

    def run(unicast: bool) -> pd.DataFrame:
        channel = Channel(ExponentialDelay(1e-3), BernoulliLoss(0.2), seed=9)
        world = World([Clock(), Clock(), Clock()], _Switching(), channel)  # type: ignore[arg-type]
        node = world.nodes[0]

        def fire() -> None:
            if unicast:
                for v in node.neighbors():
                    node.send(v, "beacon")
            else:
                node.broadcast("beacon")

        node.every_local(0.1, fire)
        world.run(2.05)
        return world.trace.to_frame("messages")

    b, u = run(False), run(True)
    assert set(b.loc[b["t_send"] < 1.0, "dst"]) == {1} and set(b.loc[b["t_send"] > 1.0, "dst"]) == {1, 2}
    assert _bits(b) == _bits(u)


def test_new_message_is_the_dataclass() -> None:
    m = new_message(3, BROADCAST, "beacon", (1.0, 2.0))
    ref = Message(3, BROADCAST, "beacon", (1.0, 2.0))
    assert m == ref and hash(m) == hash(ref) and repr(m) == repr(ref) and type(m) is Message
    with pytest.raises(AttributeError):
        m.kind = "x"  # type: ignore[misc]


@pytest.mark.parametrize("drift", [None, Drift(0.3, 2.0)])
@pytest.mark.parametrize(("jitter", "resolution"), [(0.0, 0.0), (1e-6, 0.0), (0.0, 1e-7), (1e-6, 1e-7)])
def test_read_closures_read_what_the_method_reads(
    drift: Drift | None, jitter: float, resolution: float
) -> None:
    """The per-clock ``read`` closure against ``Clock.read`` (the general method) on a twin clock
    of the same seed: the same readings bit for bit, across jitter blocks; after a fault both
    fall back to the method."""
    kw = dict(drift=drift, read_jitter_s=jitter, resolution_s=resolution, seed=3)
    fast, slow = Clock(20.0, 0.5, **kw), Clock(20.0, 0.5, **kw)  # type: ignore[arg-type]
    times = np.sort(np.random.default_rng(0).random(700) * 50.0).tolist()
    assert [fast.read(t) for t in times] == [Clock.read(slow, t) for t in times]
    fast.step(60.0, 1e-3)
    slow.step(60.0, 1e-3)
    assert "read" not in fast.__dict__
    later = [60.0 + t for t in times]
    assert [fast.read(t) for t in later] == [Clock.read(slow, t) for t in later]


def test_the_chained_normal_stream_is_its_blocks_in_order() -> None:
    """The jitter and drift streams: standard normals × std, block after block, to the bit."""
    gen = np.random.default_rng(2)
    blocks = [(gen.standard_normal(_BLOCK) * 1e-6).tolist() for _ in range(1000 // _BLOCK + 1)]
    a = _normals(np.random.default_rng(2), 1e-6)
    assert list(itertools.islice(a, 1000)) == list(itertools.chain.from_iterable(blocks))[:1000]


def test_random_geometric_points_are_the_demo_topology() -> None:
    """The topology links exactly the pairs of points within the range (brute force)."""
    points, radius = random_geometric_points(60, 8.0, seed=2)
    assert radius == pytest.approx(math.sqrt(8.0 / (59 * math.pi)), rel=1e-15)
    d = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    want = {(u, v) for u in range(60) for v in range(u + 1, 60) if d[u, v] <= radius}
    got = {tuple(sorted(e)) for e in random_geometric_topology(60, 8.0, seed=2).edges(0.0).tolist()}
    assert got == want
    world = build_demo(60, seed=2, mean_degree=8.0)
    assert {tuple(sorted(e)) for e in world.topology.edges(0.0).tolist()} == want


def test_the_kernel_benchmark_skips_wsnsimpy_with_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """No network, no pip: the side-by-side figure becomes one line saying why, nothing raises."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[2] / "benchmarks" / "bench_kernel.py"
    spec = importlib.util.spec_from_file_location("bench_kernel_under_test", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)

    def no_pip(target: str) -> None:
        raise RuntimeError("ERROR: No matching distribution found for wsnsimpy==1.0.1")

    monkeypatch.setattr(bench, "install_wsnsimpy", no_pip)
    lines = bench.wsnsimpy_lines(10.0, 1.0)
    assert len(lines) == 1 and lines[0].startswith("wsnsimpy: skipped") and "No matching" in lines[0]


class _InPlace:
    """A user topology that hands out its own per-node lists (or arrays) and edits them in place."""

    n_nodes = 4

    def __init__(self, as_array: bool) -> None:
        self._lists: list[list[int]] = [[] for _ in range(4)]
        self._phase: int | None = None
        self._as_array = as_array

    def neighbors(self, u: int, t: float) -> list[int] | np.ndarray:
        phase = int(t) % 2
        if phase != self._phase:
            self._phase = phase
            for nb in self._lists:
                nb.clear()
            for a, b in [(0, 1), (2, 3)] if phase == 0 else [(0, 2), (0, 3)]:
                self._lists[a].append(b)
                self._lists[b].append(a)
        return np.array(self._lists[u], dtype=np.int64) if self._as_array else self._lists[u]

    def edges(self, t: float) -> np.ndarray:
        return np.zeros((0, 2), np.int64)


@pytest.mark.parametrize("as_array", [False, True], ids=["list", "array"])
def test_a_broadcast_goes_to_the_neighbours_at_send_time_whatever_container(as_array: bool) -> None:
    """A topology may return a list it edits later, or an array: each broadcast goes (and its rows
    say it went) to the neighbours neighbors() gave at its send time."""
    world = World([Clock() for _ in range(4)], _InPlace(as_array), Channel())  # type: ignore[arg-type]
    received: list[tuple[float, int]] = []

    class Heard(Application):
        kinds = ("b",)

        def on_message(self, message: Message, rx_local_s: float) -> None:
            received.append((message.payload, self.node.id))

    for node in world.nodes:
        node.attach(Heard())
    sender = world.nodes[0]
    sender.every_local(0.5, lambda: sender.broadcast("b", sender.timestamp()), first_local_s=0.25)
    world.run(4.0)
    expect = [(t, v) for t in np.arange(0.25, 4.0, 0.5) for v in ((1,) if int(t) % 2 == 0 else (2, 3))]
    assert sorted(received) == expect
    rows = world.trace.to_frame("messages")
    assert list(zip(rows["t_send"], rows["dst"])) == expect


def test_neighbour_tuples_hold_the_nodes_own_id_objects() -> None:
    """Ids past CPython's small-int cache (256): the built-in topologies' neighbour tuples hold
    the very int objects ``World`` numbers its nodes with (``netsim.topology.node_ids``)."""
    from mobility.connectivity import RangeTopology
    from mobility.waypoint import RandomWaypoint

    n = 600
    edges = [(u, u + 1) for u in range(n - 1)]
    static = StaticTopology(n, edges)
    world = World([Clock() for _ in range(n)], static)
    ids = [node.id for node in world.nodes]
    assert ids == list(range(n))
    assert all(v is ids[v] for u in (0, 299, 300, 598) for v in static.neighbors(u, 0.0))
    model = RandomWaypoint(n, area_m=(200.0, 200.0), speed_mps=(1.0, 2.0), pause_s=0.0, seed=1)
    ranged = RangeTopology(model, 30.0, seed=1)
    seen = [v for u in range(n) for v in ranged.neighbors(u, 12.5)]
    assert len(seen) > n and all(v is ids[v] for v in seen)
    assert sorted(set(seen)) == sorted({int(x) for e in ranged.edges(12.5) for x in e})


@pytest.mark.parametrize(
    "loss, delay",
    [
        (BernoulliLoss(0.3), ExponentialDelay(0.002, 0.001)),
        (GilbertElliottLoss(0.1, 0.3, 0.05, 0.9), UniformDelay(0.001, 0.004)),
        (NoLoss(), ConstantDelay(0.003)),
    ],
)
def test_a_link_stream_is_its_blocks_of_verdicts_in_order(loss, delay) -> None:
    """A link's first 300 verdicts (5 blocks of 64, the Gilbert–Elliott chain's state carried
    across them) are the loss and delay blocks of ``rng.generator(seed, "link", u, v)``, drawn
    alternately, each delay replaced by LOST where lost."""
    channel = Channel(delay, loss, seed=11)
    gen = rng.generator(11, "link", 3, 5)
    losses, delays = loss.blocks(gen), delay.blocks(gen)
    plain: list[float] = []
    for lost, d in itertools.islice(zip(losses, delays), 5):
        plain.extend(np.where(lost, LOST, d).tolist())
    link = channel.link(3, 5)
    assert channel.link(3, 5) is link  # one stream per link
    got = list(itertools.islice(link, 300))
    assert np.array_equal(np.array(got).view(np.uint64), np.array(plain[:300]).view(np.uint64))
    if not isinstance(loss, NoLoss):
        assert LOST in got[64:] and any(v != LOST for v in got[64:])
