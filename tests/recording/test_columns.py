"""The arrow columns built in one piece equal what rerun's own (item-by-item) Batch classes make."""

import numpy as np
import rerun as rr

from codrive_cli.recording.columns import column, offsets, times, values

TRANSLATION = rr.Transform3D.descriptor_translation()
COLORS = rr.Boxes3D.descriptor_colors()
STRIPS = rr.LineStrips3D.descriptor_strips()
LABELS = rr.Points3D.descriptor_labels()


def test_vectors_colours_and_strings_match_rerun_batches():
    points = np.arange(12, dtype=np.float64).reshape(4, 3)
    assert values(TRANSLATION, points).equals(rr.components.Translation3DBatch(points).as_arrow_array())
    packed = np.array([0xFF0000FF, 0x00FF00FF], dtype=np.uint32)
    assert values(COLORS, packed).equals(rr.components.ColorBatch(packed).as_arrow_array())
    assert values(LABELS, ["r0 waiting", "r1 dest"]).equals(rr.components.TextBatch(["r0 waiting", "r1 dest"])
                                                            .as_arrow_array())


def test_points_cut_into_strips_match_rerun_line_strips():
    points = np.arange(18, dtype=np.float32).reshape(6, 3)
    strips = values(STRIPS, points, strip_lengths=[2, 0, 4])
    expected = rr.components.LineStrip3DBatch([points[:2], points[:0], points[2:]]).as_arrow_array()
    assert strips.type == expected.type
    assert strips.to_pylist() == expected.to_pylist()


def test_rows_are_cut_by_offsets():
    assert offsets([2, 0, 3]).tolist() == [0, 2, 2, 5]
    rows = column(COLORS, values(COLORS, np.arange(5)), offsets([2, 0, 3])).as_arrow_array()
    assert rows.to_pylist() == [[0, 1], [], [2, 3, 4]]
    assert column(COLORS, values(COLORS, np.arange(2))).as_arrow_array().to_pylist() == [[0], [1]]


def test_times_are_rounded_to_the_nanosecond_like_set_time():
    t = np.array([0.1, 0.3, 1.001, 1.003, 2.5])   # 1.001 s * 1e9 is 1000999999.99... in binary floating point
    (index,) = times(t)
    assert index.timeline_name() == "sim_time"
    nanos = index.as_arrow_array().cast("int64").to_pylist()
    assert nanos == [round(1e9 * float(s)) for s in t] == [100_000_000, 300_000_000, 1_001_000_000, 1_003_000_000,
                                                           2_500_000_000]
