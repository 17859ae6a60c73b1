"""Demo previews: contacts and force arrows visible over the hand, a finger legend, no piled-up tick labels."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from softact.demo import load_demo
from softact.synth.preview import preview_figure, render_frame
from softact.synth.virtual_demo import hold_frame

DEMO = Path(__file__).resolve().parents[2] / "demos" / "tripod_pinch_sphere.npz"


@pytest.fixture(scope="module")
def demo():
    """The shipped tripod pinch demo and its middle hold frame."""
    d = load_demo(DEMO)
    return d, hold_frame(d)


def test_contacts_visible_over_hand(tmp_path: Path, demo) -> None:
    """Drawing the hold frame's contacts changes ≥ 15 pixels per contact (markers and arrows not hidden by the mesh)."""
    import matplotlib.image as mpimg

    d, t = demo
    k = int((d.contact_frame == t).sum())
    assert k >= 3
    without = dataclasses.replace(d, contact_frame=np.where(d.contact_frame == t, -1, d.contact_frame))
    kw = {"views": ((20.0, -60.0),), "title": "preview", "closeup": False}
    a = mpimg.imread(render_frame(d, t, tmp_path / "with.png", **kw))[..., :3]
    b = mpimg.imread(render_frame(without, t, tmp_path / "without.png", **kw))[..., :3]
    changed = int((np.abs(a - b).max(axis=-1) > 0.3).sum())
    assert changed >= 15 * k, changed


def test_legend_names_fingers_contacts_and_scale(demo) -> None:
    """The figure legend names the five fingers, the palm, the object, contact points and the arrow scale."""
    d, t = demo
    fig = preview_figure(d, t)
    labels = [x.get_text() for leg in fig.legends for x in leg.get_texts()]
    for name in ("thumb", "index", "middle", "ring", "little", "palm", "object", "contact point"):
        assert name in labels
    assert any("1 cm/N" in s for s in labels)
    assert len(fig.axes) == 4  # three views and the close-up of the contacts


def test_tick_labels_do_not_overlap(demo) -> None:
    """In every panel the drawn tick labels of an axis do not overlap, nor does the z label overlap the z ticks."""
    d, t = demo
    fig = preview_figure(d, t)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            lo, hi = sorted(axis.get_view_interval())
            boxes = [lab.get_window_extent(renderer) for lab, loc in zip(axis.get_ticklabels(), axis.get_ticklocs())
                     if lab.get_visible() and lab.get_text() and lo - 1e-9 <= loc <= hi + 1e-9]
            for i in range(len(boxes)):
                for j in range(i + 1, len(boxes)):
                    assert not boxes[i].overlaps(boxes[j]), (axis.axis_name, boxes[i], boxes[j])
            if axis is ax.zaxis and axis.label.get_text():  # upright label: its box is tight
                label = axis.label.get_window_extent(renderer)
                assert not any(label.overlaps(b) for b in boxes), (label, boxes)
