"""The paper's asynchronous estimator on local clocks (Algorithm 1, sec. 3.1.1).

Every ``iteration_s`` of its own clock a node (i) applies the update law to the
measurements gathered since its last update and increments its local k, then
(ii) ``start_s`` later opens a two-way session of ``rounds`` rounds, ``spacing_s``
apart, with every current neighbour of higher id (the lower id measures). Replies
carry the neighbour's current estimates; when the session closes the initiator
adds its complete rounds to the pair's history and turns the whole history into
ζ_uv (``estimate_rounds``), then sends the result, with its own estimates, to the
neighbour, which uses ζ_vu = −ζ_uv.

The history (``PairHistory``, one per neighbour, kept while the pair is out of range):
the complete rounds of the pair's last ``window`` sessions that had at least one
(``window`` counts sessions, not rounds), less those older than ``window_s`` of the
initiator's local time (None: no age limit). A session yields a measurement when it
has at least one complete round (which carries the neighbour's current estimates) and
the history holds at least ``min_rounds`` rounds. With ``window`` ≥ 2 and fewer than
``skew_sessions`` sessions held (default 2), the measurement is its offset only (a slope
within one short session is noise, percent-level for ms jitter over 60 ms, ppm-level over
faults-rwp's 1.5 s; using it when it disagreed with the estimates by > 3 SD was tried and
broke faults-rwp's recovery). Two sessions one update apart still give a slope with the
sessions' offset noise over one period (≈ 1.6 ppm for faults-rwp's 5 µs jitter over 5 s):
under the skew-compensated model a node's skew error δ moves its offset measurements by
δ·τ (τ its clock's reading: 200 µs for 0.24 ppm at 880 s), so a pair that starts afresh
(a new encounter, a detected step) can throw its two nodes out for a sample or two; faults-rwp
waits for 4 sessions (issue 24: its 10 ms step's pairs back within 100 s 94.8 % → 100 %, all
within 30 s; 96.6 % with 3); and
the skew-compensated offset is reported at ``offset_instant`` under ``offset_at`` (issue 24):
``tau_star`` (the default) mixes the window's centroid and its newest session by this pair's
disagreement (issue 11: at the centroid, minutes old, it carried the estimates' skew error ×
that age, +116 µs on des-rwp50); ``centroid`` keeps the fit's best-determined instant (static,
settled networks: compare-grid, where τ*'s per-pair mix follows the fit's own skew error and
cost 1.5×); ``min_variance`` minimises the offset's variance at its use (the next update's
period) with the disagreement's excess pooled over the node's pairs (under mobility, des-rwp50,
which uses it: 10–13 µs better than ``tau_star``, paired; on compare-grid 5 µs worse than the centroid).
Clock steps (issue 24): when a session closes, its two-way offset is compared with the
prediction of the pair's fit of the rounds held before it (``PairHistory.add_checked``,
``protocols.pairwise.jump_test``); beyond max(k·σ̂ + slack, ``jump_s``) the history before
the session is dropped and the session starts a new one (its measurement is then that
session's offset only, as for any single session). σ̂ is the SD of new-offset − prediction
from the fit's residual variance (the new rounds' noise plus the prediction's, growing with
the lever from the fit's centroid); k is the Student-t quantile for a one-sided false-alarm
rate ``JUMP_FALSE_ALARM`` = 10⁻⁷ per session and sign at the fit's 2m − 3 degrees of freedom
(5.2 for large m); the slack is the excess of the session's one-way delays over the fit's,
which bounds its extra asymmetry. ``jump_s`` (default 20 µs, 0 = off) is the floor for fits
whose σ̂ says nothing: constant delays (σ̂ at float rounding), ticks, read jitter; it is 4×
the built-ins' delay jitter scale (Exp mean 5 µs above the 1 ms minimum; 10 µs in the compare
scenarios) and 1/5 of the reports' 100 µs recovery threshold — a smaller step is absorbed by
the window as before, its offset error at most the step. No built-in without faults triggers
(the largest innovation/threshold ratio over a run of each is < 1). ``jumps`` counts the
node's triggers, and each is a ``jump`` row in the measurements (ζ = the innovation, s).
Compared with FTSP (``protocols.ftsp``: a point off the current conversion by more than a
fixed 500 µs, TinyOS ENTRY_THROWOUT_LIMIT, is not entered, and the 4th such in a row clears
the table): the test is the same (a new point against the regression's prediction), but the
threshold scales with the fit's own noise and lever instead of one fixed limit (FTSP never
sees a step below 500 µs, and throws out every point when the jitter exceeds it), and one
session suffices (FTSP needs 4 beacon periods, converting with the stale table meanwhile);
the new session is kept, not thrown away. The price of acting on one session is a false
alarm per ≈ 5·10⁶ sessions of a pair at normal noise, and a false alarm costs the history
(the next sessions rebuild it), not a wrong estimate; an isolated outlier, which FTSP drops,
restarts the history here. A backward step larger than the history
spans is caught the same way (before it, the fit through it ran backwards: the path below
remains for ``jump_s`` = 0).
Self-step rule: a pair's step says one of its two clocks stepped, not which. Each closed session's
test (innovation, threshold) is kept by both sides of the pair: the initiator's as computed, the
responder's from the ``sync_result`` payload, which carries it in the responder's terms (−ζ/â, thr/â:
a step s of τ_v moves the prediction â·s; at 300 s and 25 ppm that is 7 ms; a step with no
measurement to send goes in a ``sync_result`` without ζ). Before its update a node has stepped
itself when every pair tested since the previous update (a pair without a fit is not tested) has
a step of this iteration or the previous one (a step between two pairs' sessions splits them over
two iterations), there are at least 2 such steps, and their intervals innovation ± threshold share
a point: each innovation is the step plus the pair's own error, which its threshold bounds (at the
10⁻⁷ false alarm), so two of one step are within thr_i + thr_j of each other (and of one sign).
Then its offset is reset — ``flagged``: unflagged, so this very update takes x̂^o from its flagged
neighbours alone (w_uu = 0; with none it stays unflagged, and its messages say so, until one);
``zero``: x̂^o moves by the common innovation s (the 1/thr²-weighted mean, s on its own clock;
ζ^o = x_u − x_v and a step +s of τ_u adds s to β_u, s/α̂_u to y_u = β_u/α_u) before the usual
update — ``self_steps`` counts it and it is a ``self_step`` row in the measurements (ζ = s, rounds =
the pairs). Its own measurements are consistent (taken after the step, with the neighbours' estimates);
a node without a self-step leaves out of this update the measurements of its pairs that stepped in
this iteration: they carry the other side's estimate from before that side's correction (a 1 s step
was ≈ 1 s/(degree + 1) on each neighbour); the next session carries the corrected one. Its
neighbours (one pair stepped each) do nothing else. A node with one tested pair cannot tell which
side stepped: nothing, and the pair's consensus pulls it back as before (two neighbours stepping at
once by the same amount would be taken for a self-step of the node between them). No built-in
without faults has a step, so none does any of this (goldens unchanged). faults-rwp's +5 ppm
frequency step of node 7 (600 s) is taken, in each of its 4 runs, for a self-step of ≈ 30 µs at
node 7 at ≈ 610 s: the right node, its clock having left every pair's fit by that much (its
frequency-step recovery within 100 µs: unchanged under ``flagged``, 1 pair of 116 fewer under ``zero``).
``window = 1`` is the single-session estimator (each skew a slope over one session's
span), bit for bit. ``fit``: ``ls`` (least squares on every round) or ``min_delay``
(on the rounds of least round-trip time; see ``protocols.pairwise``). Defaults, as in
the scenario's ``sync`` table: window = 64, window_s = None, fit = "min_delay", offset_at = "tau_star",
jump_s = 2e-5, skew_sessions = 2. The
variances that ``inverse_variance`` weights use are those of the windowed fit. (The
defaults themselves live in ``protocols.relative.SYNC_DEFAULTS``.)

Measurements per ``offset_model``:

* ``paper``: ζ^s = log α̂_uv, ζ^o = β̂_uv. Since β_uv = β_u − β_v α_u/α_v, the offset
  measurement carries the bias β_v(1 − α_u/α_v) (sec. 2.1), and so do the estimates.
* ``skew_compensated``: the offset variable is y_u = β_u/α_u, for which
  τ_u(t)/α_u − τ_v(t)/α_v = y_u − y_v exactly at any common instant t. The fit gives a
  common instant: τ_v = τ̄_v (centroid of v's stamps in the window, where the fit's
  offset is best determined) and τ_u = α̂_uv τ̄_v + β̂_uv; with
  the current skew estimates α̂_u = exp(x̂^s_u), α̂_v = exp(x̂^s_v) the measurement is
  ζ^y_uv = τ_u/α̂_u − τ_v/α̂_v, unbiased once the skews are estimated. Then
  t̂ = τ_u/α̂_u − ŷ_u.

Weights: ``unit`` or ``inverse_variance`` (1/Var ζ from the pairwise fit) or a
callable (u, v, variance) → w_vu; w_uu is the mean of that update's neighbour
weights (1 for unit weights), since only ratios matter — ``protocols.relative.WeightRule``,
the rule the fast engine and the theory use too. From local iteration
``k0`` on, a node keeps each neighbour's weight at its last value before k0 (or the
first value, for a neighbour first met later): the paper's assumption that weights
stop changing after some k_0.

``init = "flagged"`` (``protocols.relative``'s docstring): each estimate (x̂^s, x̂^o) has a
flag — set at a reference, set at a node by its first update that uses a flagged neighbour —
and every message that carries estimates carries their flags too (replies and results); an
update uses only the measurements whose neighbour estimate was flagged when sent
(``flagged_update``). A crashed node is rebuilt unflagged. ``"zero"``: no flags, the messages
and the arithmetic as before, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from netsim.channel import Message
from netsim.node import Application, Timer
from protocols.pairwise import POOL_GAIN, PairHistory, PairwiseEstimate, offset_instant
from protocols.relative import SYNC_DEFAULTS, WeightRule, Weights, check_init, flagged_update, update

__all__ = ["RelativeSync", "Reporter"]

# (node, k, τ_u, x̂^s, x̂^o) for estimates; (u, v, ζ^s, ζ^o, rounds) for measurements
Reporter = Callable[..., None]


class RelativeSync(Application):
    """One node running the relative estimator for log-skew and offset."""

    kinds = ("sync_req", "sync_resp", "sync_result")

    def __init__(
        self,
        *,
        iteration_s: float,
        rounds: int,
        min_rounds: int,
        spacing_s: float,
        start_s: float,
        weights: str | Weights | WeightRule,
        offset_model: str,
        k0: int = 0,
        window: int = SYNC_DEFAULTS["window"],
        window_s: float | None = SYNC_DEFAULTS["window_s"],
        fit: str = SYNC_DEFAULTS["fit"],
        offset_at: str = SYNC_DEFAULTS["offset_at"],
        jump_s: float = SYNC_DEFAULTS["jump_s"],
        skew_sessions: int = SYNC_DEFAULTS["skew_sessions"],
        reference: tuple[float, float] | None = None,
        initial: tuple[float, float] = (0.0, 0.0),
        init: str = "zero",
        on_update: Reporter | None = None,
        on_measurement: Reporter | None = None,
        on_jump: Reporter | None = None,
        on_self_step: Reporter | None = None,
    ) -> None:
        self.iteration_s, self.rounds, self.min_rounds = iteration_s, rounds, min_rounds
        self.spacing_s, self.start_s = spacing_s, start_s
        self.weights, self.offset_model, self.k0 = (
            (weights if isinstance(weights, WeightRule) else WeightRule(weights)),
            offset_model,
            k0,
        )
        self.window, self.window_s, self.fit, self.jump_s = window, window_s, fit, jump_s
        self.skew_sessions = skew_sessions
        self.jumps = 0  # clock steps detected: pair histories dropped by the step test
        self.self_steps = 0  # steps of this node's own clock inferred from its pairs' tests (self-step rule)
        self._tests: dict[int, tuple[float, float]] = {}  # this iteration's tests: v → (innov., thr.)
        self._jumps: dict[int, tuple[float, float, int]] = {}  # unconsumed steps: v → (innovation, thr., k)
        self._stepped: set[int] = set()  # the pairs that stepped in this iteration
        self.offset_at = offset_at
        self._excess: float | None = None  # ``min_variance``: pooled d² − Var ε over this node's pairs
        self.history: dict[int, PairHistory] = {}  # per neighbour v > id: its rounds, across encounters
        self.reference = reference
        self.x_s, self.x_o = reference if reference is not None else initial
        self.flagged_init = check_init(init, field="init") == "flagged"
        self.f_s = self.f_o = reference is not None or not self.flagged_init  # the estimates' flags
        # per neighbour v: (ζ^s, ζ^o, x̂^s_v, x̂^o_v, Var ζ^s, Var ζ^o[, v's flags f^s_v, f^o_v])
        self.k = 0
        self.pending: dict[int, tuple] = {}
        self._sessions: dict[int, _Session] = {}
        self._session_id = 0
        self._frozen: dict[tuple[int, str], float] = {}
        self.on_update, self.on_measurement, self.on_jump = on_update, on_measurement, on_jump
        self.on_self_step = on_self_step

    def start(self) -> None:
        self._report()
        self.node.every_local(self.iteration_s, self._iterate)

    # -- the iteration ------------------------------------------------------------
    def _weight(self, v: int, quantity: str, variance: float) -> float:
        key = (v, quantity)
        if self.k >= self.k0 and key in self._frozen:
            return self._frozen[key]
        w = self._frozen[key] = float(self.weights(self.node.id, v, variance))
        return w

    def _iterate(self) -> None:
        if self._tests or self._jumps:
            self._check_self_step()
        if self.reference is None and self.pending:
            if self.flagged_init:
                self._update_flagged()
            else:
                ws = [
                    (self._weight(v, "s", m[4]), m[2], m[0]) for v, m in self.pending.items() if m[0] == m[0]
                ]
                wo = [(self._weight(v, "o", m[5]), m[3], m[1]) for v, m in self.pending.items()]
                self_weight = self.weights.self_weight
                self.x_s = update(self.x_s, self_weight([w for w, _, _ in ws]), ws)
                self.x_o = update(self.x_o, self_weight([w for w, _, _ in wo]), wo)
        self.pending = {}
        self.k += 1
        self._report()
        self.node.after_local(self.start_s, self._open_sessions)

    def _update_flagged(self) -> None:
        """The update under the flagged scheme: only flagged neighbour estimates are used."""
        pending = self.pending.items()
        ws = [(self._weight(v, "s", m[4]), m[2], m[0], m[6]) for v, m in pending if m[0] == m[0]]
        wo = [(self._weight(v, "o", m[5]), m[3], m[1], m[7]) for v, m in pending]
        self.x_s, self.f_s = flagged_update(self.x_s, self.f_s, ws)
        self.x_o, self.f_o = flagged_update(self.x_o, self.f_o, wo)

    # -- the self-step rule ---------------------------------------------------------
    def _note_test(self, v: int, innovation: float, threshold: float) -> None:
        """A closed session's step test of pair (me, v), innovation of x_me − x_v; untested ones ignored."""
        if threshold < math.inf:
            self._tests[v] = (innovation, threshold)
            if abs(innovation) > threshold:
                self._jumps[v] = (innovation, threshold, self.k)
                self._stepped.add(v)

    def _self_step(self) -> tuple[float, int]:
        """(the common innovation, s on this node's clock; the pairs) if this node stepped, else (NaN, 0).

        Every pair tested in this iteration has a step of this iteration or the previous one (a step
        between two pairs' sessions splits them over two iterations), there are ≥ 2 such steps, and
        their intervals innovation ± threshold share a point (pairwise |ζ_i − ζ_j| ≤ thr_i + thr_j:
        each is the step plus the pair's own error, bounded by its threshold). Each is a step,
        |ζ| > thr, so its interval excludes 0: intervals sharing a point have one sign.
        """
        recent = {v: j for v, j in self._jumps.items() if j[2] >= self.k - 1}
        self._jumps = recent
        if self.reference is not None or len(recent) < 2 or any(v not in recent for v in self._tests):
            return math.nan, 0
        values = list(recent.values())
        if max(d - t for d, t, _ in values) > min(d + t for d, t, _ in values):
            return math.nan, 0
        weights = [1.0 / (t * t) for _, t, _ in values]
        self._jumps = {}
        return sum(w * d for w, (d, _, _) in zip(weights, values)) / sum(weights), len(values)

    def _check_self_step(self) -> None:
        """Before an update: on a self-step reset the offset (unflag it, or shift it by the innovation);
        otherwise leave out the measurements of pairs that stepped (the other side's estimate predates
        its own correction)."""
        step, pairs = self._self_step()
        if step == step:
            self.self_steps += 1
            if self.on_self_step is not None:
                self.on_self_step(self.node.id, step, pairs)
            if self.flagged_init:
                self.f_o = False  # the next update takes x̂^o from the flagged neighbours alone
            else:  # ζ^o = x_u − x_v: a step +s of τ_u is +s on β_u, +s/α_u on y_u = β_u/α_u
                self.x_o += step if self.offset_model == "paper" else step / math.exp(self.x_s)
        else:
            for v in self._stepped:
                self.pending.pop(v, None)
        self._tests, self._stepped = {}, set()

    def _estimates(self) -> tuple:
        """The estimates a message carries: (x̂^s, x̂^o), and their flags under ``flagged``."""
        if self.flagged_init:
            return self.x_s, self.x_o, self.f_s, self.f_o
        return self.x_s, self.x_o

    def _report(self) -> None:
        if self.on_update is not None:
            self.on_update(self.node.id, self.k, self.node.timestamp(), self.x_s, self.x_o)

    # -- sessions (initiator side) -----------------------------------------------------
    def _open_sessions(self) -> None:
        me = self.node.id
        sessions = []
        for v in self.node.neighbors():
            if v <= me:
                continue
            self._session_id += 1
            sid = self._session_id
            session = self._sessions[sid] = _Session(sid, v)
            sessions.append(session)
        if sessions:
            _Opening(self, sessions)

    def _close(self, sid: int) -> None:
        session = self._sessions.pop(sid)
        v, done = session.v, session.done
        history = self.history.get(v)
        if history is None:
            history = self.history[v] = PairHistory(self.window, self.window_s)
        test = seen = (math.nan, math.inf)  # the step test here, and seen from v (v's clock units)
        if done and self.window > 1:  # a step test against the pair's fit (window = 1: nothing to drop)
            prior = history.fit
            test = history.add_tested(np.array([done[r] for r in sorted(done)]), self.jump_s, self.fit)
            self._note_test(v, *test)
            if prior is not None and test[1] < math.inf:  # τ_v + s moves the prediction a·s: s = −ζ/a
                seen = (-test[0] / prior.alpha, test[1] / prior.alpha)
            if abs(test[0]) > test[1]:
                self.jumps += 1
                if self.on_jump is not None:
                    self.on_jump(self.node.id, v, test[0], len(done))
        elif done:
            history.add_session(np.array([done[r] for r in sorted(done)]))
        if not done or len(history) < self.min_rounds or session.x is None:
            if self.on_measurement is not None:
                self.on_measurement(self.node.id, v, math.nan, math.nan, len(done))
            self._notice(v, seen)
            return
        fit = history.refit(self.fit)
        if not fit.alpha > 0 and history.sessions > 1:  # a clock ran backwards across the window
            history = self.history[v] = PairHistory(self.window, self.window_s)  # a discontinuity:
            history.add_session(np.array([done[r] for r in sorted(done)]))  # start again from this one
            fit = history.refit(self.fit)
        if not fit.alpha > 0:  # even one session runs backwards (a step within it): no measurement
            if self.on_measurement is not None:
                self.on_measurement(self.node.id, v, math.nan, math.nan, len(done))
            self._notice(v, seen)
            return
        x_s_v, x_o_v = session.x[:2]
        zeta_s = math.log(fit.alpha)
        tau_v = fit.tau_v_mid_s
        if self.window > 1:  # window = 1: the single-session estimator, bit for bit
            d = self.x_s - x_s_v - zeta_s
            if history.sessions < self.skew_sessions:
                zeta_s = math.nan  # a slope within one session (or a few) is noise: its offset only
            else:
                tau_v = self._offset_instant(fit, history.newest_centre(), d)
        if self.offset_model == "paper":
            zeta_o, var_o = fit.beta, fit.beta_var
        else:
            tau_u = fit.alpha * tau_v + fit.beta
            var_o = fit.offset_mid_var + (tau_v - fit.tau_v_mid_s) ** 2 * fit.log_alpha_var
            zeta_o = tau_u / math.exp(self.x_s) - tau_v / math.exp(x_s_v)
        if self.on_measurement is not None:
            self.on_measurement(self.node.id, v, zeta_s, zeta_o, fit.rounds)
        self.pending[v] = (zeta_s, zeta_o, x_s_v, x_o_v, fit.log_alpha_var, var_o, *session.x[2:])
        result = (zeta_s, zeta_o, fit.log_alpha_var, var_o, *seen, *self._estimates())
        self.node.send(v, "sync_result", result)

    def _notice(self, v: int, seen: tuple[float, float]) -> None:
        """A step without a measurement: a ``sync_result`` without ζ (None), so the responder learns of it."""
        if abs(seen[0]) > seen[1]:
            self.node.send(v, "sync_result", (None, None, None, None, *seen, *self._estimates()))

    def _offset_instant(self, fit: PairwiseEstimate, newest_s: float, d: float) -> float:
        """``offset_instant`` under ``offset_at``; ``min_variance`` first pools d² − Var ε."""
        if self.offset_at != "min_variance":
            return offset_instant(fit, newest_s, d, at=self.offset_at)
        sample = d * d - fit.log_alpha_var
        if sample == sample:
            pool = self._excess
            self._excess = sample if pool is None else pool + POOL_GAIN * (sample - pool)
        # used at the next update's estimates: from boundary k + 1 to k + 2, mean 1.5 periods after
        # boundary k, whose session's centre is start_s + rounds·spacing_s/2 after it
        lead = 1.5 * self.iteration_s - self.start_s - self.rounds * self.spacing_s / 2
        excess = math.nan if self._excess is None else self._excess
        return offset_instant(fit, newest_s, d, at="min_variance", excess=excess, use_s=newest_s + lead)

    # -- messages ------------------------------------------------------------------------
    def on_message(self, message: Message, rx_local_s: float) -> None:
        kind, p = message.kind, message.payload
        if kind == "sync_req":  # responder: T2 now, T3 at send
            sid, r, t1 = p
            self.node.send(
                message.src, "sync_resp", (sid, r, t1, rx_local_s, self.node.timestamp(), *self._estimates())
            )
        elif kind == "sync_resp":
            sid, r, t1, t2, t3, *x_v = p
            session = self._sessions.get(sid)
            if session is not None:  # a late reply to a closed session is dropped
                session.done[r] = (t1, t2, t3, rx_local_s)
                session.x = tuple(x_v)  # (x̂^s_v, x̂^o_v[, f^s_v, f^o_v])
        else:  # sync_result: the lower-id neighbour's measurement of x_src − x_me
            zeta_s, zeta_o, var_s, var_o, innovation, threshold, *x_u = p
            self._note_test(message.src, innovation, threshold)  # the initiator's test, seen from here
            if zeta_o is not None:
                self.pending[message.src] = (-zeta_s, -zeta_o, x_u[0], x_u[1], var_s, var_o, *x_u[2:])


class _Session:
    """One two-way session with neighbour ``v``: its complete rounds (``done``: r → T1..T4) and
    the neighbour's estimates of its last reply (``x``: x̂^s_v, x̂^o_v[, their flags])."""

    __slots__ = ("sid", "v", "done", "x")

    def __init__(self, sid: int, v: int) -> None:
        self.sid, self.v = sid, v
        self.done: dict[int, tuple[float, float, float, float]] = {}
        self.x: tuple | None = None


class _Opening:
    """The sessions a node opened at one instant, stepped together on one re-armed timer:
    round r of each, in opening order, at base + r·spacing_s; their closes at base +
    rounds·spacing_s. One queue entry instead of one per neighbour (at 1000 nodes the queue
    holds ≈ 1 900 entries on average, not ≈ 9 000).

    The events come in the order one timer per session gave — those timers' entries were
    consecutive, and the only entries taken between their re-arms were this node's own
    deliveries, a delay later — with one exception: a delivery due at exactly the instant
    of the next round (a constant delay equal to a multiple of spacing_s) now runs before
    the whole round, where one timer per session interleaved it with the sessions' rounds.

    A forward clock step past the next round's time (the counter jumped beyond it) fires
    that round at once and keeps the spacing from there."""

    __slots__ = ("app", "sessions", "r", "base", "timer")

    def __init__(self, app: RelativeSync, sessions: list[_Session]) -> None:
        self.app, self.sessions, self.r = app, sessions, 0
        self.timer: Timer | None = app.node.after_local(0.0, self.step)
        self.base = self.timer.target_local_s

    def step(self) -> None:
        app, r = self.app, self.r
        if r == app.rounds:
            self.timer = None  # no opening ↔ timer cycle left for the cyclic GC
            for session in self.sessions:
                app._close(session.sid)
            return
        node = app.node
        send, timestamp = node.send, node.timestamp
        for session in self.sessions:
            send(session.v, "sync_req", (session.sid, r, timestamp()))
        self.r = r + 1
        now = node.local_s()
        if self.base + (r + 1) * app.spacing_s < now:  # a forward step skipped the next round's time
            self.base = now - r * app.spacing_s  # this round was now: the next one spacing_s later
        self.timer.rearm(self.base + (r + 1) * app.spacing_s)  # type: ignore[union-attr]
