"""Read-only values of the frozen records (obr_pin.frozen): FrozenDict and frozen arrays."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from obr_pin.frozen import FrozenDict, frozen


def test_frozen_is_a_read_only_float_copy() -> None:
    source = np.arange(6, dtype=np.int64).reshape(2, 3)
    out = frozen(source)
    assert out.dtype == np.float64 and out.shape == (2, 3)
    np.testing.assert_array_equal(out, source)
    with pytest.raises(ValueError, match="read-only"):
        out[0, 0] = 1.0
    source[0, 0] = 7  # a copy: the caller's array stays its own
    assert out[0, 0] == 0.0
    writable = np.ones(3)
    assert not np.shares_memory(frozen(writable), writable)
    assert writable.flags.writeable


def test_frozen_dict_reads_like_a_dict_refuses_writes_and_pickles() -> None:
    items = FrozenDict({"a": 1, "b": [2]})
    assert dict(items) == {"a": 1, "b": [2]} and items == FrozenDict({"b": [2], "a": 1})
    with pytest.raises(TypeError):
        items["c"] = 3  # type: ignore[index]
    assert pickle.loads(pickle.dumps(items)) == items
