"""Every invalid parameter fails at construction with a ValueError naming it."""

from __future__ import annotations

import math

import pytest

from netsim import (
    BernoulliLoss,
    Channel,
    Clock,
    ConstantDelay,
    Drift,
    ExponentialDelay,
    GammaDelay,
    GilbertElliottLoss,
    StaticTopology,
    Trace,
    TruncatedNormalDelay,
    UniformDelay,
    World,
)

CASES = [
    ("skew_ppm", lambda: Clock(skew_ppm=math.nan)),
    ("skew_ppm", lambda: Clock(skew_ppm=-2e6)),  # α = 1 + ppm·1e-6 ≤ 0
    ("skew_ppm", lambda: Clock(skew_ppm="40")),
    ("offset_s", lambda: Clock(offset_s=math.inf)),
    ("resolution_s", lambda: Clock(resolution_s=-1e-6)),
    ("read_jitter_s", lambda: Clock(read_jitter_s=-1.0)),
    ("seed", lambda: Clock(read_jitter_s=1e-6)),
    ("drift.step_std_ppm", lambda: Drift(step_std_ppm=-1.0, change_interval_s=1.0)),
    ("drift.change_interval_s", lambda: Drift(step_std_ppm=1.0, change_interval_s=0.0)),
    ("drift.bounds_ppm", lambda: Drift(1.0, 1.0, bounds_ppm=(10.0, -10.0))),
    ("within drift.bounds_ppm", lambda: Clock(200.0, drift=Drift(1.0, 1.0, (-100, 100)), seed=1)),
    ("delay_s", lambda: ConstantDelay(-0.1)),
    ("high_s", lambda: UniformDelay(2.0, 1.0)),
    ("mean_s", lambda: ExponentialDelay(0.0)),
    ("mean_s must be > min_s", lambda: ExponentialDelay(1e-3, min_s=2e-3)),
    ("shape", lambda: GammaDelay(shape=-1.0, scale_s=1.0)),
    ("scale_s", lambda: GammaDelay(shape=1.0, scale_s=math.nan)),
    ("scale_s", lambda: TruncatedNormalDelay(1.0, scale_s=-0.5)),
    ("high_s", lambda: TruncatedNormalDelay(1.0, 0.1, low_s=2.0, high_s=1.0)),
    ("holds no mass", lambda: TruncatedNormalDelay(-100.0, 0.1, low_s=0.0, high_s=1.0)),
    ("p ", lambda: BernoulliLoss(1.5)),
    ("p ", lambda: BernoulliLoss(math.nan)),
    ("p_good_to_bad", lambda: GilbertElliottLoss(-0.1, 0.5)),
    ("loss_bad", lambda: GilbertElliottLoss(0.1, 0.5, loss_bad=2.0)),
    ("must not both be 0", lambda: GilbertElliottLoss(0.0, 0.0)),
    ("n_nodes", lambda: StaticTopology(0, [])),
    ("outside 0..3", lambda: StaticTopology(4, [(0, 99)])),
    ("self-loop", lambda: StaticTopology(4, [(2, 2)])),
    ("clocks must have one clock per node", lambda: World([Clock()], StaticTopology(2, []))),
    ("period_s", lambda: World([Clock()], StaticTopology(1, [])).nodes[0].every_local(0.0, print)),
    ("delta_s", lambda: World([Clock()], StaticTopology(1, [])).nodes[0].after_local(-1.0, print)),
    ("tau_s", lambda: World([Clock(0, 5.0)], StaticTopology(1, [])).nodes[0].at_local(1.0, print)),
    ("until_s", lambda: World([Clock()], StaticTopology(1, [])).run(-1.0)),
    ("delay must be a DelayModel", lambda: Channel(delay=0.1)),  # type: ignore[arg-type]
    ("unknown tables", lambda: Trace(record={"mesages": False})),
]


@pytest.mark.parametrize("field, build", CASES, ids=[f"{i}-{c[0]}" for i, c in enumerate(CASES)])
def test_invalid_parameter_is_named(field: str, build) -> None:
    with pytest.raises(ValueError) as info:
        build()
    message = str(info.value)
    assert field.strip() in message or field in message, message
    assert "\n" not in message
