"""analysis.budget.pooled: the runs' per-part moments merged into those of all deliveries together."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.budget import pooled


def test_pooled_moments_are_those_of_the_deliveries_together() -> None:
    gen = np.random.default_rng(3)
    runs = {
        r: {"send": gen.uniform(0, 1e-3, n), "jitter": gen.normal(r * 1e-6, 1e-6, n)}
        for r, n in ((0, 50), (1, 80))
    }
    rows = [(r, part, len(x), x.mean(), x.var()) for r, parts in runs.items() for part, x in parts.items()]
    table = pd.DataFrame(rows, columns=["run", "part", "n", "mean_s", "var_s2"]).assign(share=np.nan)
    out = pooled(table).set_index("part")
    assert list(out.index) == ["send", "jitter"]
    for part in ("send", "jitter"):
        every = np.concatenate([runs[0][part], runs[1][part]])
        assert out.loc[part, "n"] == 130
        assert out.loc[part, "mean_us"] == pytest.approx(every.mean() * 1e6, rel=1e-12)
        assert out.loc[part, "sd_us"] == pytest.approx(every.std() * 1e6, rel=1e-10)
    variances = (out["sd_us"] ** 2).to_numpy()
    np.testing.assert_allclose(out["share"], variances / variances.sum(), rtol=1e-12)
    assert pooled(table.iloc[:0]).empty
