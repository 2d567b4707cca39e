"""Plots a reader understands (issue 19): every quantity of `experiment cluster`'s table
with its unit and its zeros at zero, per-leg legends, colour bars as tall as their maps,
titles that say what and which run, no frame named by a symbol only."""

import numpy as np
import pytest

from mrowa.tools import plots
from mrowa.tools.experiments import cluster_experiment as ke


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions save, kept open to be read."""
    got = []
    monkeypatch.setattr(plots, "save", lambda fig, path, dpi: got.append(fig))
    return got


def summary_rows():
    rows = []
    for crc in ("CRC-16/EN-13757", "none"):
        for ber in (1e-4, 1e-3, 1e-2):
            rows.append({"crc": crc, "channel": "bsc", "ber": ber, "runs": 2,
                         "corrupted_accepted": 0 if crc != "none" else round(ber * 1e5),
                         "corrupted_commands_applied": 0 if crc != "none" else 30,
                         "max_foot_error_mm": 5.0, "falls": 0, "min_stability_margin_mm": 9.0,
                         "distance_m": 0.5, "halted": 0.0})
    return rows


def test_the_cluster_plot_draws_every_metric_with_its_unit_and_zero_at_zero(figures):
    ke.plot(summary_rows(), "x.png", "10 s a run, seeds 1-2")
    fig = figures[0]
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == [m.replace("_", " ") for m in ke.METRICS]
    assert "10 s a run, seeds 1-2" in fig._suptitle.get_text()
    for ax, m in zip(panels, ke.METRICS):
        assert ax.get_ylabel() == ke.PLOTTED[m][0] and ax.get_xlabel()
        if ke.PLOTTED[m][1]:                      # a count: zero is a place on the axis
            assert ax.get_yscale() == "symlog"
            ys = np.concatenate([line.get_ydata() for line in ax.get_lines()])
            assert 0.0 in ys and ax.get_ylim()[0] <= 0.0
    legend = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert legend == ["CRC-16/EN-13757", "none"]


def ground_truth(n=50):
    t = np.arange(n)
    feet = np.zeros((n, 6, 3))
    feet[:, :, 0] = np.array([-160, 160, -180, 180, -160, 160])
    feet[:, :, 1] = t[:, None] * 4.0
    return {"body_position_mm": np.stack([np.zeros(n), t * 4.0, np.full(n, 100.0)], axis=1),
            "foot_position_mm": feet, "foot_contact": np.ones((n, 6), dtype=bool)}


def test_the_path_plot_names_each_leg_and_its_colour_bar_is_the_maps_height(figures):
    from mrowa.scenario import default
    plots.plot_body_path(ground_truth(), default().terrain, "p.png", "scenario default, seed 1")
    fig = figures[0]
    fig.canvas.draw()
    ax, bar = fig.axes[0], fig.axes[1]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert [f"leg {k}'s foot on the ground" for k in range(1, 7)] == [t for t in texts if t.startswith("leg")]
    assert "seed 1" in ax.get_title() and bar.get_ylabel() == "terrain height, mm"
    a, b = ax.get_position(), bar.get_position()
    assert b.height == pytest.approx(a.height, rel=0.01) and b.y0 == pytest.approx(a.y0, abs=0.01)


def test_the_gait_plot_names_its_frame_in_words(figures, capsys):
    from mrowa.cli import main
    assert main(["gait", "--steps", "2", "--plot", "g.png"]) == 0
    titles = [ax.get_title() for ax in figures[0].axes]
    assert all("O_R" not in t for t in titles) and any("body frame" in t for t in titles)
