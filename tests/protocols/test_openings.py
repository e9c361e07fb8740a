"""A node's sessions opened at one instant share one re-armed timer (``protocols.sync._Opening``).

The tables must be those of one timer per session (the scheduling before openings), bit for
bit — also where events tie exactly: identical clocks without jitter, constant delays of 0
and of 1 ms, every node opening its sessions at the same instants. The one documented
exception: a delivery due at exactly the next round's instant (delay = spacing_s) now runs
before the whole round.
"""

from __future__ import annotations

import pandas as pd
import pytest

import netsim
from netsim.lab.scenario import load_scenario
from protocols import sync


class _OneTimerPerSession:
    """The reference: each session on its own timer, round r at base + r·spacing_s."""

    def __init__(self, app: sync.RelativeSync, session: sync._Session) -> None:
        self.app, self.session, self.r = app, session, 0
        self.timer = app.node.after_local(0.0, self.step)
        self.base = self.timer.target_local_s

    def step(self) -> None:
        app, r, session = self.app, self.r, self.session
        if r == app.rounds:
            app._close(session.sid)
            return
        node = app.node
        node.send(session.v, "sync_req", (session.sid, r, node.timestamp()))
        self.r = r + 1
        self.timer.rearm(self.base + (r + 1) * app.spacing_s)


def _open_one_timer_each(self: sync.RelativeSync) -> None:
    me = self.node.id
    for v in self.node.neighbors():
        if v <= me:
            continue
        self._session_id += 1
        session = self._sessions[self._session_id] = sync._Session(self._session_id, v)
        _OneTimerPerSession(self, session)


EXACT_TIES = {
    "network.skew_ppm": 0.0,
    "network.offset_s": 0.0,
    "clocks.read_jitter_s": 0.0,
    "clocks.resolution_s": 0.0,
}

CASES = {
    "des-rwp50, 16 nodes": ("des-rwp50", {"network.nodes": 16, "estimator.iterations": 8}),
    "faults-rwp, 14 nodes (crashes, clock steps)": ("faults-rwp", {"network.nodes": 14}),
    "ties, delay 0": ("des-rwp50", {"network.nodes": 10, "estimator.iterations": 5, **EXACT_TIES,
                                    "channel.delay": {"kind": "constant", "delay_s": 0.0}}),
    "ties, delay 1 ms": ("des-rwp50", {"network.nodes": 10, "estimator.iterations": 5, **EXACT_TIES,
                                       "channel.delay": {"kind": "constant", "delay_s": 1e-3}}),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CASES))
def test_one_timer_per_opening_gives_the_tables_of_one_timer_per_session(
    case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    name, overrides = CASES[case]
    spec = load_scenario(name, overrides={**overrides, "record.messages": True})
    runs = 1 if name == "faults-rwp" else 2
    shared = netsim.run(spec, runs=runs, seed=5, engine="des")
    with monkeypatch.context() as m:
        m.setattr(sync.RelativeSync, "_open_sessions", _open_one_timer_each)
        each = netsim.run(spec, runs=runs, seed=5, engine="des")
    assert len(shared.messages) > 1000
    for table in ("estimates", "measurements", "messages"):
        pd.testing.assert_frame_equal(getattr(shared, table), getattr(each, table), check_exact=True)


def test_a_forward_clock_step_past_the_next_round_fires_it_at_once_then_keeps_the_spacing() -> None:
    """Node 4's counter jumps 3 s at t = 41.1 s, mid-session (rounds 1 s apart): before, re-arming
    the skipped round refused a target in the past and the run died; now the round fires at the
    jump and the rest follow spacing_s of its clock apart."""
    spec = load_scenario("des-rwp50", overrides={"network.nodes": 12, "estimator.iterations": 8}).to_dict()
    spec["faults"] = [{"kind": "clock_step", "nodes": [4], "offset_s": 3.0, "at_s": 41.1}]
    spec["record"]["messages"] = True
    res = netsim.run(spec, runs=1, seed=0, engine="des")
    sent = res.messages.query("src == 4 and kind == 'sync_req' and 41.0 < t_send < 47.2").t_send
    rounds = sorted(set(sent))
    assert rounds[0] == 41.1 and len(rounds) == 7
    gaps = [b - a for a, b in zip(rounds, rounds[1:])]
    assert max(abs(g - 1.0) for g in gaps) < 1e-4  # 1 s of a ±50 ppm clock (+ the 0.1 µs tick)


def test_a_delivery_at_the_next_rounds_instant_runs_before_the_round() -> None:
    """delay = spacing_s = 1 s on identical clocks: the replies reaching u at a round's instant
    are all sent before u's requests of that round (one timer per session interleaved them)."""
    overrides = {
        "network.nodes": 10,
        "estimator.iterations": 5,
        **EXACT_TIES,
        "record.messages": True,
        "channel.delay": {"kind": "constant", "delay_s": 1.0},
        "channel.loss": {"kind": "none"},
    }
    m = netsim.run(load_scenario("des-rwp50", overrides=overrides), runs=1, seed=5, engine="des").messages
    m = m.reset_index(drop=True)
    checked = 0
    for (u, t), requests in m[m.kind == "sync_req"].groupby(["src", "t_send"]):
        replies = m[(m.kind == "sync_resp") & (m.dst == u) & (m.t_send == t)]
        if len(replies):
            assert replies.index.max() < requests.index.min()
            checked += 1
    assert checked > 20
