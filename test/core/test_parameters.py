"""core/parameters.py: a Param accepts what its text says and refuses the rest, naming why."""
from dataclasses import dataclass, field

import pytest

from zmp_mm_control.core.parameters import Param, field_params, param


def test_bounds_types_and_choices():
    p = Param('m/s', 'speed', minimum=0.0, exclusive_minimum=True, maximum=5.0)
    assert p.text() == 'speed [m/s], > 0 and <= 5'
    assert p.check(1.0, 1.0) is None and p.check(5.0, 1.0) is None
    assert p.check(0.0, 1.0) == 'must be > 0 and <= 5'
    assert p.check(5.5, 1.0) == 'must be > 0 and <= 5'
    assert 'finite number' in p.check(float('nan'), 1.0)
    assert 'finite number' in p.check(True, 1.0)           # a bool is no number
    n = Param('-', 'iterations', minimum=1, integer=True)
    assert n.check(3, 100) is None and 'integer' in n.check(3.0, 100)
    assert n.check(0, 100) == 'must be >= 1'
    c = Param('-', 'form', choices=('a', 'b'))
    assert c.check('a', 'a') is None and c.check('c', 'a') == "must be one of ['a', 'b']"
    assert c.check(1, 'a') == 'must be a string'
    b = Param('-', 'on')
    assert b.check(False, True) is None and b.check(1, True) == 'must be a boolean'
    v = Param('m', 'point')
    assert v.check([0.1, 0.2], (0.2, 0.0)) is None
    assert v.check([0.1], (0.2, 0.0)) == 'must be 2 finite numbers'


def test_field_params_needs_every_field_described():
    @dataclass(frozen=True)
    class Config:
        a: float = field(default=1.0, metadata=param('s', 'a time'))
        b: int = 2

    with pytest.raises(ValueError, match=r'Config\.b has no unit'):
        field_params(Config)
    assert set(field_params(Config, {'b': None})) == {'a', 'b'}
    with pytest.raises(ValueError, match=r"no fields \['c'\]"):
        field_params(Config, {'b': None, 'c': None})
