"""The Python module: import, numpy round trip, clear errors on bad arrays."""

import numpy as np
import pytest
import quadrig


def test_version():
    assert quadrig.__version__.count(".") == 2


def test_positions_round_trip():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(7, 5, 3))
    a[2, 3] = np.nan
    back, missing = quadrig.check_positions(a)
    assert back.shape == (7, 5, 3) and back.dtype == np.float64
    np.testing.assert_array_equal(np.isnan(back), np.isnan(a))
    np.testing.assert_array_equal(back[~np.isnan(a)], a[~np.isnan(a)])
    assert missing[3] == pytest.approx(1 / 7) and missing[0] == 0.0


def test_non_contiguous_input():
    a = np.arange(2 * 4 * 3, dtype=np.float64).reshape(2, 4, 3)[:, ::2, :]
    back, _ = quadrig.check_positions(a)
    np.testing.assert_array_equal(back, a)


def test_wrong_dtype_is_type_error():
    with pytest.raises(TypeError, match="float64"):
        quadrig.check_positions(np.zeros((3, 4, 3), dtype=np.float32))


def test_not_an_array_is_type_error():
    with pytest.raises(TypeError, match="numpy array"):
        quadrig.check_positions([[[0.0, 0.0, 0.0]]])


@pytest.mark.parametrize("shape", [(3, 4), (3, 4, 2), (2, 3, 4, 3)])
def test_wrong_shape_is_value_error(shape):
    with pytest.raises(ValueError, match="shape"):
        quadrig.check_positions(np.zeros(shape))


def test_half_missing_sample_is_value_error():
    a = np.zeros((2, 2, 3))
    a[1, 0, 1] = np.nan
    with pytest.raises(ValueError, match="marker 0 at frame 1"):
        quadrig.check_positions(a)
