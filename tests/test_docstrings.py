"""The numpydoc examples of the geometry modules run and print what they say."""
import doctest

import pytest

import uavspline.corner
import uavspline.ppoly
import uavspline.smooth


@pytest.mark.parametrize("module", [uavspline.corner, uavspline.smooth, uavspline.ppoly],
                         ids=lambda m: m.__name__)
def test_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0
