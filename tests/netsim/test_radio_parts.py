"""The radio's delay parts (netsim.radio, netsim.medium under mac = "none"): each part's moments
against its model, what an ``app`` and a ``mac`` timestamp see, and the two-way bias of an
asymmetric link. Tolerances: 5 standard errors of the sample statistic (the mean's σ/√N, the
variance's √((m₄ − s⁴)/N), ``tests.conftest.variance_se``): a false failure per ~10⁶ runs."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from netsim.delay import ExponentialDelay, GammaDelay, UniformDelay
from netsim.node import Application
from netsim.radio import C_MPS, Asymmetry, Radio
from tests.conftest import variance_se, within_se
from tests.netsim.radio_helpers import Pinger, radio_world

N = 4000
SEND, RECEPTION, RECEIVE = UniformDelay(0.0, 1e-3), UniformDelay(5e-6, 30e-6), GammaDelay(2.0, 1e-4)
ACCESS = ExponentialDelay(2e-4, 1e-4)  # channel.delay: the access part under mac = "none"
DISTANCE_M, ASYM_S, JITTER_S = 150.0, 7e-5, 2e-6


def _ping_world(timestamp: str, offsets: list[float] | None = None) -> tuple[Any, Any, Pinger]:
    radio = Radio(
        timestamp=timestamp,
        send=SEND,
        reception=RECEPTION,
        receive=RECEIVE,
        stamp_jitter_s=JITTER_S,
        asymmetry=Asymmetry(links={(0, 1): ASYM_S}),
    )
    positions = np.array([[0.0, 0.0], [DISTANCE_M, 0.0]])
    world, path = radio_world(2, [(0, 1)], radio, delay=ACCESS, positions=positions, offsets_s=offsets)
    sender = world.attach(0, Pinger([0.01 * (i + 1) for i in range(N)], dst=1))
    receiver = world.attach(1, Pinger())
    world.run(0.01 * (N + 2))
    assert len(receiver.got) == N and sender.got == []
    return world, path, receiver


def test_each_part_has_its_models_moments() -> None:
    _, path, _ = _ping_world("app")
    parts = path.parts
    assert parts is not None and len(parts) == N
    for name, model in (("send", SEND), ("access", ACCESS), ("reception", RECEPTION), ("receive", RECEIVE)):
        x = np.array([getattr(p, name) for p in parts])
        assert within_se(x.mean(), model.mean, x.std() / math.sqrt(N)), name
        assert within_se(x.var(), model.variance, variance_se(x)), name
    # the deterministic parts, exactly: 40 bytes at 250 kbit/s, 150 m at c, the given asymmetry
    assert {p.transmission for p in parts} == {40 * 8 / 250e3}
    assert {p.propagation for p in parts} == {DISTANCE_M / C_MPS}
    assert {p.asymmetry for p in parts} == {ASYM_S}
    assert path.radio.variance("send") == SEND.variance and path.radio.variance("propagation") == 0.0


def test_an_app_timestamp_sees_every_part() -> None:
    world, path, receiver = _ping_world("app", offsets=[0.0, 0.25])
    error = np.array([rx - tx for _, tx, rx in receiver.got]) - 0.25  # β_1 − β_0 = 0.25 s
    constant = 40 * 8 / 250e3 + DISTANCE_M / C_MPS + ASYM_S
    mean = SEND.mean + ACCESS.mean + RECEPTION.mean + RECEIVE.mean + constant
    variance = SEND.variance + ACCESS.variance + RECEPTION.variance + RECEIVE.variance
    assert within_se(error.mean(), mean, error.std() / math.sqrt(N))
    assert within_se(error.var(), variance, variance_se(error))
    # the messages rows: t_send the app's send, delay to the app's delivery = the parts' sum
    rows = world.trace.to_frame("messages")
    sums = np.array(
        [
            p.send + p.access + p.transmission + p.propagation + p.asymmetry + p.reception + p.receive
            for p in path.parts
        ]
    )
    assert np.allclose(np.sort((rows.t_recv - rows.t_send).to_numpy()), np.sort(sums), rtol=0, atol=1e-12)


def test_a_mac_timestamp_sees_only_propagation_and_jitter() -> None:
    world, path, receiver = _ping_world("mac", offsets=[0.0, 0.25])
    error = np.array([rx - tx for _, tx, rx in receiver.got]) - 0.25
    # j_rx − j_tx: two independent N(0, σ²) captures; the asymmetry sits in the receive chain (seen too)
    assert within_se(error.mean(), DISTANCE_M / C_MPS + ASYM_S, error.std() / math.sqrt(N))
    assert within_se(error.var(), 2 * JITTER_S**2, variance_se(error))
    assert path.radio.stamp_variance() == 2 * JITTER_S**2
    # still delivered to the application at the full delay
    rows = world.trace.to_frame("messages")
    delay = (rows.t_recv - rows.t_send).to_numpy()
    assert delay.min() > 40 * 8 / 250e3 and within_se(
        delay.mean(),
        SEND.mean
        + ACCESS.mean
        + RECEPTION.mean
        + RECEIVE.mean
        + 40 * 8 / 250e3
        + DISTANCE_M / C_MPS
        + ASYM_S,
        delay.std() / math.sqrt(N),
    )


class TwoWay(Application):
    """u sends t1; v answers at once with (t1, t2, t3); u keeps θ̂ = ((t2 − t1) − (t4 − t3))/2."""

    kinds = ("req", "resp")

    def __init__(self, peer: int, times: list[float]) -> None:
        self.peer, self.times, self.offsets = peer, times, []

    def start(self) -> None:
        for t in self.times:
            self.node.at_local(t + self.node.local_s(), self.ask)

    def ask(self) -> None:
        self.node.send(self.peer, "req", self.node.timestamp())

    def on_message(self, message: Any, rx_local_s: float) -> None:
        if message.kind == "req":
            self.node.send(message.src, "resp", (message.payload, rx_local_s, self.node.timestamp()))
        else:
            t1, t2, t3 = message.payload
            self.offsets.append(((t2 - t1) - (rx_local_s - t3)) / 2)


@pytest.mark.parametrize("timestamp", ["app", "mac"])
def test_two_way_offset_bias_is_half_the_asymmetry(timestamp: str) -> None:
    radio = Radio(timestamp=timestamp, asymmetry=Asymmetry(("uniform", 0.0, 5e-4)), stamp_jitter_s=1e-6)
    world, path = radio_world(2, [(0, 1)], radio, delay=ACCESS, offsets_s=[0.0, 0.004], seed=3)
    n = 2000
    u = world.attach(0, TwoWay(1, [0.01 * (i + 1) for i in range(n)]))
    world.attach(1, TwoWay(0, []))
    world.run(0.01 * (n + 2))
    theta = np.array(u.offsets) - 0.004  # the estimate minus β_1 − β_0
    d01, d10 = path.asymmetry_s(0, 1), path.asymmetry_s(1, 0)
    assert d01 != d10  # drawn per directed link
    # ((t2 − t1) − (t4 − t3))/2 = (β_1 − β_0) + (d_01 − d_10)/2: the parts' random terms are zero-mean
    # differences (same laws both ways), the constant asymmetry is not
    se = theta.std() / math.sqrt(len(theta))
    assert len(theta) == n
    assert abs(d01 - d10) / 2 > 10 * se  # the bias is resolved, not within the noise
    assert within_se(theta.mean(), (d01 - d10) / 2, se)


def test_the_budget_splits_the_stamps_error_variance_by_part() -> None:
    _, path, receiver = _ping_world("app")
    budget = path.budget()
    assert set(budget) == {
        *("send", "access", "transmission", "propagation", "reception", "receive"),
        "asymmetry",
        "spike",
    }
    error = np.array([rx - tx for _, tx, rx in receiver.got])
    total = sum(var for _, _, var in budget.values())
    # the parts are independent: their sample variances add up to the error's, within its SE
    assert within_se(total, error.var(), variance_se(error))
    assert budget["send"][0] == N and budget["transmission"][2] < 1e-30  # constant (float rounding)
    _, path, _ = _ping_world("mac")
    assert set(path.budget()) == {"propagation", "asymmetry", "jitter"}
    assert within_se(
        path.budget()["jitter"][2], 2 * JITTER_S**2, 2 * JITTER_S**2 * math.sqrt(2 / N)
    )  # normal: SE of s² = σ²√(2/N)
