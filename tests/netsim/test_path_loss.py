"""Path loss: PRR(d) in closed form, measured reception against it, streams, refusals, a scenario run."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy import integrate

import netsim
from netsim import Application, Channel, Clock, ConstantDelay, StaticTopology, World
from netsim.lab.fields import thaw
from netsim.lab.scenario import as_scenario, load_scenario
from netsim.loss import BernoulliLoss
from netsim.pathloss import PathLoss, ber
from netsim.validate import ConfigError
from tests.conftest import within_se


class Quiet(Application):
    """Receives pings and does nothing: the channel's verdicts are in the messages table."""

    kinds = ("ping",)

    def on_message(self, message, rx_local_s: float) -> None:
        pass


def star(model: PathLoss, distances: list[float], frames: int, seed: int = 0) -> tuple[World, np.ndarray]:
    """Node 0 at the origin broadcasts ``frames`` pings, once a second, to receivers 1..k at
    ``distances`` (all its neighbours). Returns the world and the messages' lost flags per receiver."""
    n = len(distances) + 1
    angles = np.linspace(0.0, 2 * np.pi, n - 1, endpoint=False)
    where = np.zeros((n, 2))
    where[1:, 0], where[1:, 1] = np.cos(angles) * distances, np.sin(angles) * distances
    channel = Channel(ConstantDelay(1e-3), model, seed=seed)
    channel.set_positions(lambda t: where)
    topology = StaticTopology(n, [(0, v) for v in range(1, n)])
    world = World([Clock(0.0, 0.0) for _ in range(n)], topology, channel)
    for node in world.nodes:
        node.attach(Quiet())
    sender = world.nodes[0]
    sender.every_local(1.0, lambda: sender.broadcast("ping"))
    world.run(frames + 0.5)
    msg = world.trace.to_frame("messages")
    lost = msg.pivot_table(index="t_send", columns="dst", values="lost", aggfunc="first")
    assert lost.shape == (frames, n - 1)
    return world, lost.to_numpy(dtype=bool)


# -- closed forms -------------------------------------------------------------------


def oqpsk_ber_by_hand(snr_db: float) -> float:
    """IEEE 802.15.4-2006 E.4.1.7, summed term by term with math (no numpy)."""
    g = 10 ** (snr_db / 10)
    total = sum((-1) ** k * math.comb(16, k) * math.exp(20 * g * (1 / k - 1)) for k in range(2, 17))
    return 8 / 15 / 16 * total


@pytest.mark.parametrize("snr_db", [-10.0, -3.0, 0.0, 1.0, 3.0])
def test_oqpsk_ber_is_the_standards_sum(snr_db: float) -> None:
    assert ber(snr_db, "oqpsk") == pytest.approx(oqpsk_ber_by_hand(snr_db), rel=1e-9, abs=1e-300)


def test_ber_limits_and_known_points() -> None:
    # γ → 0: Σ_{k≥2} (−1)^k C(16, k) = (1 − 1)^16 − 1 + 16 = 15, so BER → (8/15)(1/16)·15 = ½
    assert ber(-80.0, "oqpsk") == pytest.approx(0.5, rel=1e-6)
    assert ber(-80.0, "ncfsk") == pytest.approx(0.5, rel=1e-6)
    assert ber(40.0, "oqpsk") == 0.0 and ber(40.0, "ncfsk") == 0.0
    # at high SNR the k = 2 term rules: BER ≈ (8/15)(1/16)·120·e^(−10γ) = 4·e^(−10γ); at γ = 10 the
    # k = 3 term is 560/120·e^(−10γ/3) ≈ 2e−14 of it
    assert ber(10.0, "oqpsk") == pytest.approx(4 * math.exp(-100.0), rel=1e-12)
    # NCFSK: ½·exp(−γ/2·B_N/R), Mica2's B_N/R = 30 kHz / 19.2 kbps
    expected = 0.5 * math.exp(-(10**0.6) / 2 * 30 / 19.2)
    assert ber(6.0, "ncfsk", 30 / 19.2) == pytest.approx(expected, rel=1e-12)
    snr = np.linspace(-20, 20, 401)
    assert np.all(np.diff(ber(snr)) <= 0) and np.all(np.diff(ber(snr, "ncfsk")) <= 0)


def test_prr_is_monotone_in_distance_with_limits_0_and_1() -> None:
    model = PathLoss(shadowing_db=0.0)
    d = np.geomspace(1.0, 1000.0, 2000)
    p = model.prr(d)
    assert np.all(np.diff(p) <= 0)
    assert p[0] == 1.0 and p[-1] < 1e-100
    # (1 − BER)^(8f) by hand at one point, and the frame size's effect: PRR_2f = PRR_f²
    snr = model.snr_db(100.0)
    assert snr == pytest.approx(0.0 - 40.0 - 30.0 * 2 - (-100.0))
    assert model.prr(100.0) == pytest.approx((1 - oqpsk_ber_by_hand(snr)) ** 400, rel=1e-9)
    assert PathLoss(frame_bytes=100).prr(100.0) == pytest.approx(model.prr(100.0) ** 2, rel=1e-9)
    # below d0 the reference distance's power: the model holds beyond d0 only
    assert model.rssi_dbm(0.0) == model.rssi_dbm(0.5) == model.rssi_dbm(1.0) == -40.0


def test_cutoff_is_where_prr_falls_to_the_level() -> None:
    model = PathLoss()
    for level in (1e-3, 0.5, 0.999):
        d = model.cutoff_m(level)
        assert model.prr(d, 0.0) == pytest.approx(level, rel=1e-6)
        assert model.prr(d * 1.01) < level < model.prr(d * 0.99)
    # k·σ of luck moves it out by 10^(kσ/10η)
    lucky = model.cutoff_m(1e-3, shadow_db=8.0)
    assert lucky == pytest.approx(model.cutoff_m(1e-3) * 10 ** (8 / 30), rel=1e-9)


def test_expected_prr_is_the_integral_over_the_shadowing_law() -> None:
    model = PathLoss(shadowing_db=4.0, hardware_cov_db2=[[3.7, -3.3], [-3.3, 6.0]])
    s = math.sqrt(16.0 + 3.7 + 6.0)
    for d in (60.0, 110.0, 160.0):

        def law(x: float, d: float = d) -> float:
            return model.prr(d, x) * math.exp(-x * x / (2 * s * s)) / (s * math.sqrt(2 * math.pi))

        value, error = integrate.quad(law, -12 * s, 12 * s, points=[-s, 0.0, s], limit=200)
        assert model.expected_prr(d) == pytest.approx(value, abs=10 * error + 1e-9)


def test_a_static_link_is_bernoulli_and_the_model_has_no_single_loss_rate() -> None:
    model = PathLoss()
    assert math.isnan(model.loss_rate) and math.isnan(model.mean_burst_length)
    link = model.at(110.0)
    assert link.loss_rate == pytest.approx(1 - model.prr(110.0))
    assert link.mean_burst_length == pytest.approx(1 / model.prr(110.0))


# -- measured against the model -----------------------------------------------------


def test_measured_reception_matches_prr_without_shadowing() -> None:
    model = PathLoss(shadowing_db=0.0)
    distances = [80.0, 95.0, 105.0, 110.0, 115.0, 122.0, 140.0]
    frames = 3000
    _, lost = star(model, distances, frames)
    for j, d in enumerate(distances):
        p = float(model.prr(d))
        # binomial SE of the reception ratio √(p(1−p)/N); within_se's 5 SE (plus one frame for p ≈ 0 or 1)
        assert within_se(1 - lost[:, j].mean(), p, math.sqrt(p * (1 - p) / frames) + 1 / frames), (d, p)


def test_measured_reception_with_shadowing_matches_its_expectation() -> None:
    model = PathLoss(shadowing_db=4.0)
    d, links, frames = 110.0, 120, 200
    _, lost = star(model, [d] * links, frames, seed=3)
    ratios = 1 - lost.mean(axis=0)  # one per link: PRR(d, X_link) plus binomial noise
    # the mean of i.i.d. per-link ratios: SE = their sample std / √links (shadowing and frames both in it)
    assert within_se(ratios.mean(), model.expected_prr(d), ratios.std(ddof=1) / math.sqrt(links))
    assert ratios.std() > 0.2  # links at one distance differ: the grey region


def test_shadowing_is_symmetric_and_drawn_per_link() -> None:
    model = PathLoss(shadowing_db=4.0)
    world, _ = star(model, [50.0, 60.0, 70.0], 1)
    radio = world.channel.link_budget
    assert radio is not None
    assert radio.shadow_db(0, 2) == radio.shadow_db(2, 0)
    assert len({radio.shadow_db(0, v) for v in (1, 2, 3)}) == 3
    # its own stream: the same value in a fresh channel on the same seed, whatever else was asked first
    other = Channel(loss=model, seed=0)
    other.set_positions(lambda t: np.zeros((4, 2)))
    assert other.link_budget is not None
    other.link_budget.shadow_db(1, 3)
    assert other.link_budget.shadow_db(2, 0) == radio.shadow_db(0, 2)
    # RSSI is what the link budget says with that shadowing
    assert radio.rssi_dbm(0, 2, 0.0) == pytest.approx(model.rssi_dbm(60.0, radio.shadow_db(0, 2)))


def test_hardware_variance_makes_links_asymmetric() -> None:
    model = PathLoss(shadowing_db=0.0, hardware_cov_db2=[[3.7, -3.3], [-3.3, 6.0]])
    channel = Channel(loss=model, seed=5)
    channel.set_positions(lambda t: np.array([[0.0, 0.0], [100.0, 0.0]]))
    radio = channel.link_budget
    assert radio is not None
    assert radio.snr_db(0, 1, 0.0) != radio.snr_db(1, 0, 0.0)
    # the per-node draws have Zuniga's covariance: N_u = t11·z1, T_u = t12·z1 + t22·z2
    pairs = np.array([(radio.noise_floor_dbm(u) + 100.0, radio.tx_offset_db(u)) for u in range(4000)])
    cov = np.cov(pairs.T)
    # the sample covariance's entries have SE ≈ √((S_ii·S_jj + S_ij²)/n) ≤ √(6·6·2/4000) ≈ 0.13 dB²
    np.testing.assert_allclose(cov, [[3.7, -3.3], [-3.3, 6.0]], atol=5 * 0.13)


def test_a_constant_prr_link_is_the_bernoulli_link_bit_for_bit() -> None:
    model = PathLoss(shadowing_db=0.0)
    d = 110.0
    _, lost = star(model, [d], 500, seed=11)
    bern = Channel(ConstantDelay(1e-3), BernoulliLoss(1 - float(model.prr(d))), seed=11)
    verdicts = [next(bern.link(0, 1)) for _ in range(500)]
    assert lost[:, 0].tolist() == [v == -1.0 for v in verdicts]


def test_same_seed_same_verdicts_other_seed_others() -> None:
    model = PathLoss(shadowing_db=4.0)
    _, a = star(model, [100.0, 110.0, 120.0], 300, seed=1)
    _, b = star(model, [100.0, 110.0, 120.0], 300, seed=1)
    _, c = star(model, [100.0, 110.0, 120.0], 300, seed=2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_mobile_distance_is_read_at_send_time() -> None:
    """A receiver moving away at 1 m/s: reception follows PRR(d(t_send))."""
    model = PathLoss(shadowing_db=0.0)
    channel = Channel(ConstantDelay(1e-3), model, seed=0)
    channel.set_positions(lambda t: np.array([[0.0, 0.0], [60.0 + t, 0.0]]))
    world = World([Clock(0.0, 0.0), Clock(0.0, 0.0)], StaticTopology(2, [(0, 1)]), channel)
    for node in world.nodes:
        node.attach(Quiet())
    world.nodes[0].every_local(0.5, lambda: world.nodes[0].broadcast("ping"))
    world.run(150.0)
    msg = world.trace.to_frame("messages")
    early, late = msg[msg.t_send < 20.0], msg[msg.t_send > 90.0]  # d < 80 m: PRR = 1; d > 150 m: PRR ≈ 0
    assert not early.lost.any() and late.lost.all()
    assert set(msg.cause[msg.lost]) == {"loss"}


# -- bad input ------------------------------------------------------------------------

GRID = load_scenario("compare-grid")


def grid_with(loss: dict, **top) -> dict:
    spec = thaw(GRID.spec)
    spec["channel"]["loss"] = {"kind": "path_loss", **loss}
    spec["topology"].update(top)
    return spec


@pytest.mark.parametrize(
    ("loss", "message"),
    [
        ({"exponent": 0.0}, "channel.loss.exponent must be > 0 and finite, got 0.0"),
        ({"exponent": 12.0}, "channel.loss.exponent must be <= 10, got 12"),
        ({"shadowing_db": -1.0}, "channel.loss.shadowing_db must be >= 0 and finite, got -1.0"),
        ({"d0_m": 0}, "channel.loss.d0_m must be > 0 and finite, got 0.0"),
        ({"tx_power_dbm": math.inf}, "channel.loss.tx_power_dbm must be finite, got inf"),
        ({"modulation": "gfsk"}, "channel.loss.modulation must be one of ['oqpsk', 'ncfsk'], got 'gfsk'"),
        ({"frame_bytes": 0}, "channel.loss.frame_bytes must be >= 1, got 0"),
        ({"frame_bytes": 2.5}, "channel.loss.frame_bytes must be an integer, got 2.5"),
        ({"noise_bandwidth_ratio": -1}, "channel.loss.noise_bandwidth_ratio must be > 0 and finite"),
        ({"hardware_cov_db2": [1, 2]}, "channel.loss.hardware_cov_db2 must be [[S_nn, S_nt], [S_nt, S_tt]]"),
        ({"hardware_cov_db2": [[1, 0.5], [0.4, 1]]}, "channel.loss.hardware_cov_db2 must be symmetric"),
        ({"hardware_cov_db2": [[1, 2], [2, 1]]}, "channel.loss.hardware_cov_db2 must have |S_nt|"),
        ({"hardware_cov_db2": [[-1, 0], [0, 1]]}, "channel.loss.hardware_cov_db2 must have variances >= 0"),
        ({"sigma": 3.0}, "unknown key channel.loss.sigma"),
    ],
)
def test_bad_parameters_are_refused_naming_the_field(loss: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        as_scenario(grid_with(loss))


def test_without_positions_the_model_is_refused_at_load() -> None:
    spec = grid_with({})
    del spec["topology"]["positions_m"]
    with pytest.raises(ConfigError, match="^channel.loss.kind = path_loss needs node positions: a mobile"):
        as_scenario(spec)
    paper = thaw(load_scenario("paper-4node").spec)
    paper["channel"]["loss"] = {"kind": "path_loss"}
    with pytest.raises(ConfigError, match="needs node positions"):
        as_scenario(paper)
    channel = Channel(loss=PathLoss())
    with pytest.raises(ConfigError, match="needs node positions"):
        channel.link(0, 1)


def test_the_plain_loss_interface_is_refused() -> None:
    with pytest.raises(ConfigError, match="decides per frame"):
        next(PathLoss().blocks(np.random.default_rng()))


# -- a scenario through netsim.run ---------------------------------------------------------


def test_grid_scenario_shows_loss_growing_with_distance() -> None:
    """compare-grid with every pair within 25 m linked (10, 14.1, 20, 22.4 m) and PRR(20 m) ≈ ½."""
    spec = grid_with({"pl_d0_db": 62.2, "shadowing_db": 0.0})
    where = np.array(spec["topology"]["positions_m"])
    n = len(where)
    dist = np.linalg.norm(where[:, None] - where[None], axis=-1)
    spec["topology"]["edges"] = [[u, v] for u in range(n) for v in range(u + 1, n) if dist[u, v] <= 25.0]
    spec["run"].update(runs=1, duration_s=60.0)
    scenario = as_scenario(spec)
    msg = netsim.run(scenario, runs=1, seed=0).messages
    d = np.round(dist[msg.src.to_numpy(), msg.dst.to_numpy()], 1)
    model = scenario.loss_model()
    seen = []
    for value in (10.0, 14.1, 20.0, 22.4):
        lost = msg.lost.to_numpy()[d == value]
        p = 1 - float(model.prr(value if value != 14.1 else math.sqrt(200.0)))
        # binomial SE of the loss ratio over the frames at that distance (5 SE, plus one frame at p ≈ 0 or 1)
        assert within_se(lost.mean(), p, math.sqrt(p * (1 - p) / len(lost)) + 1 / len(lost)), (value, p)
        seen.append(lost.mean())
    assert seen == sorted(seen) and seen[0] == 0.0 and seen[-1] > 0.95 and 0.3 < seen[2] < 0.7
    assert set(msg.cause[msg.lost]) == {"loss"}


def test_faults_take_precedence_over_path_loss_and_the_fast_engine_ignores_it() -> None:
    from netsim.lab.ignored import ignored_tables

    spec = grid_with({"pl_d0_db": 62.2, "shadowing_db": 0.0})
    spec["faults"] = [{"kind": "blackout", "at_s": 20.0, "duration_s": 10.0}]
    spec["run"].update(runs=1, duration_s=40.0)
    scenario = as_scenario(spec)
    msg = netsim.run(scenario, runs=1, seed=0).messages
    inside = msg[(msg.t_send >= 20.0) & (msg.t_send < 30.0)]
    outside = msg[(msg.t_send < 20.0) | (msg.t_send >= 30.0)]
    assert len(inside) and set(inside.cause) == {"blackout"}
    # the grid's links are 10 m apart: PRR(10 m) rounds to 1 (SNR 7.8 dB), so nothing else is lost
    assert len(outside) and not outside.lost.any()
    spec["run"]["engine"] = "fast"
    assert "channel" in ignored_tables(as_scenario(spec), "fast")


def test_on_a_mobile_topology_prr_1_is_bernoulli_0_bit_for_bit() -> None:
    """Distances read at send time leave the trajectories, the topology and every draw as they were."""
    tables = []
    for loss in ({"kind": "bernoulli", "p": 0.0}, {"kind": "path_loss", "pl_d0_db": -150.0}):
        spec = thaw(load_scenario("des-rwp50").spec)
        spec["channel"]["loss"] = loss
        spec["run"]["duration_s"] = 40.0
        spec["record"]["messages"] = True
        res = netsim.run(as_scenario(spec), runs=1, seed=0)
        tables.append((res.topology, res.messages, res.estimates))
    assert len(tables[0][1]) > 1000
    for plain, radio in zip(*tables):
        assert plain.equals(radio)
