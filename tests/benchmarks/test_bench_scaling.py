"""bench/bench_scaling.py's plot, drawn again from the committed scaling_cpu.json into a temporary
directory: every series has its own colour and marker, and the legend lies outside the axes."""

import json
import subprocess
import sys

import pytest
from helpers import ROOT

COMMITTED = ROOT / "bench" / "results" / "scaling_cpu.json"

pytest.importorskip("matplotlib", reason="the scaling plot needs the plot extra (pip install 'warp-paper[plot]')")


def test_the_scaling_plot_redrawn_from_the_committed_series_writes_only_its_png(tmp_path):
    from PIL import Image

    before = COMMITTED.read_bytes()
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_scaling.py"), "--replot", str(COMMITTED),
                          "--results", str(tmp_path / "r")], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert [p.name for p in (tmp_path / "r").iterdir()] == ["scaling_cpu.png"]
    with Image.open(tmp_path / "r" / "scaling_cpu.png") as image:
        assert image.size == (1200, 660)
    assert COMMITTED.read_bytes() == before


def test_each_series_has_its_own_colour_and_marker_and_the_legend_stays_off_the_data(tmp_path):
    from matplotlib.colors import to_hex

    sys.path.insert(0, str(ROOT))
    from bench.bench_scaling import plot_series

    series = json.loads(COMMITTED.read_text())["series"]
    assert len(series) >= 10
    fig = plot_series(series, tmp_path / "scaling.png")
    (ax,) = fig.axes
    lines = ax.get_lines()
    assert [line.get_label() for line in lines] == list(series)
    assert len({to_hex(line.get_color()) for line in lines}) == len(series)
    assert len({line.get_marker() for line in lines}) == len(series)
    renderer = fig.canvas.get_renderer()
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == list(series)
    assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
