"""`LazyEpisodes`: an episode set generated on access, the one sequence type every seeded dataset returns."""

from __future__ import annotations

from collections.abc import Sequence

from crowdzoo.core.episode import Episode


class LazyEpisodes(Sequence):
    """A split of `size` episodes made one at a time by `_episode(i)`, so 3,000 training episodes cost no memory.

    Indexing takes ints (negative from the end) and slices (a list); an index out of range raises an IndexError
    naming the dataset, the split and its size. Subclasses set `label`, `split` and `_n` and implement `_episode`.
    """

    label: str
    split: str
    _n: int

    def __len__(self) -> int:
        return self._n

    def _episode(self, i: int) -> Episode:
        raise NotImplementedError

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._n))]
        i = int(i)
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(f"{self.label} {self.split} has {self._n} episodes, index {i} is out of range")
        return self._episode(i)
