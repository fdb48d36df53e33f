"""The numpydoc examples of the geometry modules run and print what they say."""
import doctest

import pytest

import uavspline.geometry.corner
import uavspline.geometry.ppoly
import uavspline.geometry.smooth


@pytest.mark.parametrize("module", [uavspline.geometry.corner, uavspline.geometry.smooth, uavspline.geometry.ppoly],
                         ids=lambda m: m.__name__)
def test_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0
