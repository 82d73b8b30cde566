"""The success map's margin contours: drawn where the margin is continuous, not across jumps."""

import numpy as np

from kickopt._sweep_plot import _continuous_part


def test_contours_skip_only_the_cells_beside_a_jump():
    # A smooth ramp (1 cm a cell along x, 3 cm along y) with a 1.5 m jump between columns
    # 9 and 10: what a bounce just before the line does to the crossing.
    x, y = np.meshgrid(np.arange(20) * 0.01, np.arange(15) * 0.03, indexing="ij")
    margin = x + y
    margin[10:] += 1.5
    kept = _continuous_part(margin)
    assert np.all(np.isnan(kept[9:11]))
    np.testing.assert_array_equal(kept[:9], margin[:9])
    np.testing.assert_array_equal(kept[11:], margin[11:])
    # A field without jumps is drawn whole, NaN (no crossing) stays NaN.
    margin = x + y
    margin[0, 0] = np.nan
    np.testing.assert_array_equal(_continuous_part(margin), margin)
