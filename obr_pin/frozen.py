"""Read-only values for frozen records: a mapping that pickles (``types.MappingProxyType`` does not),
for records that must travel to parallel workers, and read-only float arrays (:func:`frozen`)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

__all__ = ["FrozenDict", "frozen"]

K = TypeVar("K")
V = TypeVar("V")


class FrozenDict(Mapping[K, V]):
    """An immutable copy of a mapping: reads like a dict, refuses writes, pickles, compares by value."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[K, V] | None = None) -> None:
        self._items: dict[K, V] = dict(items or {})

    def __getitem__(self, key: K) -> V:
        return self._items[key]

    def __iter__(self) -> Iterator[K]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"FrozenDict({self._items!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Mapping) and dict(self._items) == dict(other)

    def __hash__(self) -> int:
        return hash(tuple(sorted((repr(k), repr(v)) for k, v in self._items.items())))

    def __reduce__(self) -> tuple[Any, ...]:
        return (FrozenDict, (self._items,))


def frozen(array: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """A float64 copy of ``array`` that refuses writes (for the fields of a frozen dataclass)."""
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out
