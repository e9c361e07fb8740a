"""A node's sessions opened at one instant share one re-armed timer (``protocols.sync._Opening``).

The tables must be those of one timer per session (the scheduling before openings), bit for
bit — also where events tie exactly: identical clocks without jitter, constant delays of 0
and of 1 ms, every node opening its sessions at the same instants.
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
