"""Figures of long logs are thinned for drawing only (pipeline.report.figures.DRAW_MAX_POINTS)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pipeline.report import figures


def test_long_series_are_drawn_every_kth_sample_short_ones_whole() -> None:
    fig, ax = plt.subplots()
    n = 3 * figures.DRAW_MAX_POINTS + 7
    t = np.arange(n) * 1e-3
    y = np.sin(t)
    (line,) = figures._plot(ax, t, y, color="k")
    xd, yd = line.get_data()
    assert len(xd) <= figures.DRAW_MAX_POINTS
    k = round(n / len(xd))
    assert np.array_equal(xd, t[::k]) and np.array_equal(yd, y[::k])  # samples, not averages
    (short,) = figures._plot(ax, t[:1000], y[:1000])
    assert np.array_equal(short.get_xdata(), t[:1000])
    # a keyword array of the same length (fill_between's where=) is thinned with the rest
    coll = figures._fill_between(ax, t, 0, 1, where=y > 0)
    assert coll is not None
    plt.close(fig)
