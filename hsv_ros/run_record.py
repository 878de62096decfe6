"""Time histories of a run, topic by topic, whatever engine produced them."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class TopicTrace:
    """Samples of one topic: stamps (s) and a column per named signal."""

    names: tuple[str, ...]
    t: np.ndarray
    values: np.ndarray  #: shape (samples, len(names))

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    def __len__(self) -> int:
        return len(self.t)


class TraceBuilder:
    """Append samples, then :meth:`build` a :class:`TopicTrace`."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.t: list[float] = []
        self.rows: list[Sequence[float]] = []

    def append(self, t: float, row: Sequence[float]) -> None:
        self.t.append(t)
        self.rows.append(row)

    def build(self) -> TopicTrace:
        values = np.array(self.rows, dtype=float).reshape(len(self.rows), len(self.names))
        return TopicTrace(self.names, np.array(self.t, dtype=float), values)


@dataclass
class RunRecord:
    """Traces keyed by topic name, plus how the run was made."""

    topics: dict[str, TopicTrace]
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, topic: str) -> TopicTrace:
        return self.topics[topic]
