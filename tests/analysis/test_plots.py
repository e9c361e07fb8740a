"""Figures: the data drawn is the data given, theory overlays included, files written headless."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import plots, stats, theory
from netsim import ConfigError
from tests.analysis.test_stats import table

GRAPHS = [[[0, 1]], [[1, 2]], [[2, 3], [0, 3]]]
P = [[0.3, 0.0, 0.7], [0.1, 0.5, 0.4], [0.0, 0.5, 0.5]]


def test_moments_with_theory_overlay(tmp_path) -> None:
    g = np.random.default_rng(0)
    s = stats.error_stats(table(g.standard_normal((40, 4, 11))))
    system = theory.build(GRAPHS, P, [0], 4, 1e-4)
    tr, ss = system.transient(10, initial_mean=1.0), system.steady_state()
    fig = plots.plot_moments(s, 2, transient=tr, steady=ss, path=tmp_path / "fig3.png")
    ax_mean, ax_var = fig.axes
    mc, th = ax_var.lines[0], ax_var.lines[1]
    np.testing.assert_allclose(mc.get_ydata(), s[s["node"] == 2]["var"])
    np.testing.assert_allclose(th.get_ydata(), tr.variance[2])
    assert ax_var.lines[2].get_ydata()[0] == pytest.approx(ss.variance[2])
    assert (tmp_path / "fig3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_estimates_snapshots_entropies(tmp_path) -> None:
    df = table(np.arange(12.0).reshape(1, 3, 4))
    fig = plots.plot_estimates(df, [1, 2], path=tmp_path / "fig5.pdf")
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_ydata(), [4.0, 5, 6, 7])
    assert (tmp_path / "fig5.pdf").read_bytes()[:4] == b"%PDF"
    pos = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0]])
    fig = plots.plot_snapshots([(pos, [(0, 1)]), (pos, [(0, 1), (1, 2)])], area_m=(100, 100))
    assert [len(ax.collections[0].get_segments()) for ax in fig.axes] == [1, 2]
    fig = plots.plot_entropies(
        {"iid": [1.58, 1.5, 1.5], "markov": [1.58, 1.5, 0.7]}, path=tmp_path / "f7.svg"
    )
    np.testing.assert_allclose(fig.axes[0].lines[1].get_ydata(), [1.58, 1.5, 0.7])
    assert (tmp_path / "f7.svg").exists()


def test_bad_input(tmp_path) -> None:
    df = table(np.zeros((1, 1, 2)))
    with pytest.raises(ConfigError, match="no rows for node 7"):
        plots.plot_moments(stats.error_stats(df), 7)
    with pytest.raises(ConfigError, match="must end in .png, .pdf or .svg"):
        plots.plot_estimates(df, [0], path=tmp_path / "x.jpeg")
