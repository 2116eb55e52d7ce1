"""Validation figures of `walker identify` (SPEC 4, thesis figs 14-21)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from walker.errors import WalkerError
from walker.learn.identification import identify
from walker.learn.synthetic_recordings import synthesize_set


@pytest.fixture(scope="module")
def result():
    recs = synthesize_set(("forward", "turn360_left"), np.random.default_rng(5), speeds=("fast",))
    return identify(recs)


def test_figure_shows_recorded_model_and_input(result):
    pytest.importorskip("matplotlib")
    from walker.viz.plotting_identify import validation_figure

    fig = validation_figure(result.validation[0])
    axes = fig.get_axes()
    assert len(axes) == 4  # v and omega panels, each with its input axis
    v_panel = axes[0]
    labels = [line.get_label() for line in v_panel.get_lines()]
    assert labels == ["recorded", "model"]
    np.testing.assert_array_equal(v_panel.get_lines()[1].get_ydata(), result.validation[0].v_model)
    assert "forward_fast_1.csv: forward, fast" in fig._suptitle.get_text()


def test_plot_validation_writes_unique_files(result, tmp_path):
    pytest.importorskip("matplotlib")
    from walker.viz.plotting_identify import plot_validation

    paths = plot_validation(result, tmp_path / "out")
    assert [p.name for p in paths] == ["forward_fast_1_validation.png",
                                       "turn360_left_fast_1_validation.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_missing_matplotlib_says_what_to_install(result, tmp_path, monkeypatch):
    from walker.viz.plotting_identify import plot_validation

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(WalkerError,
                       match=r"plotting needs matplotlib: pip install 'walker\[plot\]'"):
        plot_validation(result, tmp_path / "out")
    assert not (tmp_path / "out").exists()
