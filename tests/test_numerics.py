"""The named floating-point guards: what each is for, checked on quotients that round the wrong way."""
import math

import railmc.kernels.vti as vti
from railmc import numerics


def test_whole_intervals_does_not_count_a_rounding_error_as_one_more():
    assert 2.1 / 0.7 > 3  # the quotient lands a rounding error above 3
    assert math.ceil(2.1 / 0.7) == 4
    assert numerics.whole_intervals(2.1, 0.7) == 3
    assert numerics.whole_intervals(2.1 + 1e-6, 0.7) == 4  # a real excess still counts


def test_whole_steps_does_not_count_a_rounding_error_as_one_fewer():
    assert 0.3 / 0.1 < 3  # the quotient lands a rounding error below 3
    assert math.floor(0.3 / 0.1) == 2
    assert numerics.whole_steps(0.3, 0.1) == 3
    assert numerics.whole_steps(0.3 - 1e-6, 0.1) == 2


def test_the_kernels_restate_the_guard_they_cannot_import():
    assert vti.WHOLE_NUMBER_TOLERANCE == numerics.WHOLE_NUMBER_TOLERANCE
