"""A campaign's folder while it flies: what it flies (``plan.json``) and each run's row as it lands (``runs.jsonl``).

``plan.json`` is written before the first run: the spec, the values every run shares,
the number of runs and the code's fingerprint; ``hsv campaign --resume DIR`` flies
nothing unless they are what it would fly now. ``runs.jsonl`` holds one run's row
(:func:`hsv_sil.campaign.report.rows`) a line, appended a chunk at a time as each
chunk is flown (in the order the chunks finish) and handed to the kernel at once: a
campaign stopped at any moment keeps every chunk it finished, and the line a kill
may have cut short is dropped when the campaign resumes. JSON lines rather than
Parquet: appended and read back a line at a time without a library, readable after
a kill (a Parquet file is not until its footer is written), and the cheaper of the
two here (``bench/campaign_format.py``).
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from hsv_ros.parameters import ConfigError

PLAN = 'plan.json'
RUNS = 'runs.jsonl'


def _same_json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples become lists, keys strings)."""
    return json.loads(json.dumps(value))


def create(folder: Path, plan: dict[str, Any]) -> None:
    """Start a campaign in ``folder``: write its plan.

    :raises ConfigError: the folder holds a campaign already.
    """
    if (folder / PLAN).exists():
        raise ConfigError(f'{folder} holds a campaign already: continue it with --resume {folder} or choose '
                          f'another --out')
    folder.mkdir(parents=True, exist_ok=True)
    (folder / PLAN).write_text(json.dumps(plan, indent=1) + '\n')
    (folder / RUNS).touch()


def read_plan(folder: Path) -> dict[str, Any]:
    """The plan of the campaign in ``folder``. :raises ConfigError: not a campaign folder."""
    path = folder / PLAN
    if not path.is_file() or not (folder / RUNS).is_file():
        raise ConfigError(f'--resume {folder}: not a campaign folder (no {PLAN} and {RUNS})')
    try:
        plan = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f'--resume {folder}: {PLAN} is unreadable ({exc})') from None
    if not isinstance(plan, dict) or not {'spec', 'parameters', 'runs', 'code_fingerprint'} <= set(plan):
        raise ConfigError(f'--resume {folder}: {PLAN} is not a campaign plan')
    return plan


def check_same(folder: Path, recorded: dict[str, Any], plan: dict[str, Any]) -> None:
    """:raises ConfigError: ``plan`` (what would fly now) is not the recorded one; the first difference."""
    now = _same_json(plan)
    for key, what in (('spec', 'the spec'), ('parameters', 'the parameters every run shares'),
                      ('runs', 'the number of runs'), ('code_fingerprint', 'the code (fingerprint)')):
        if now[key] != recorded[key]:
            detail = ''
            if isinstance(now[key], dict) and isinstance(recorded[key], dict):
                names = sorted(n for n in {*now[key], *recorded[key]} if now[key].get(n) != recorded[key].get(n))
                detail = ': ' + ', '.join(f'{n} {recorded[key].get(n)!r} there, {now[key].get(n)!r} now'
                                          for n in names[:3])
            else:
                detail = f': {recorded[key]!r} there, {now[key]!r} now'
            raise ConfigError(f'--resume {folder}: {what} differ(s) from the campaign recorded there{detail}')


class Rows:
    """``runs.jsonl`` of a campaign of ``n`` runs: where each run's row is (a byte offset, -1 while not flown)."""

    def __init__(self, folder: Path, n: int) -> None:
        self.path = folder / RUNS
        self.offsets = np.full(n, -1, dtype=np.int64)
        #: Each set of keys a row has, with the first run that has it (the CSV's columns, in order).
        self._keys: dict[tuple[str, ...], int] = {}
        self._scan()

    def _scan(self) -> None:
        """Index the rows already there; drop a last line cut short."""
        end = 0
        with self.path.open('rb') as f:
            for number, line in enumerate(f, 1):
                if not line.endswith(b'\n'):
                    break  # cut short by a kill: flown again
                try:
                    row = json.loads(line)
                    index = row['index']
                except (ValueError, TypeError, KeyError):
                    raise ConfigError(f'{self.path}:{number}: not a run\'s row') from None
                if not (isinstance(index, int) and 0 <= index < len(self.offsets)):
                    raise ConfigError(f'{self.path}:{number}: run {index!r} is not a run of this campaign')
                if self.offsets[index] < 0:  # a row once; a run is never written twice (tests/test_campaign.py)
                    self.offsets[index] = end
                    self._note_keys(row)
                end += len(line)
        if end != self.path.stat().st_size:
            with self.path.open('r+b') as f:
                f.truncate(end)

    def _note_keys(self, row: dict[str, Any]) -> None:
        keys = tuple(row)
        first = self._keys.get(keys)
        if first is None or row['index'] < first:
            self._keys[keys] = row['index']

    @property
    def done(self) -> int:
        return int((self.offsets >= 0).sum())

    def flown(self, index: int) -> bool:
        return bool(self.offsets[index] >= 0)

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        """Add the rows of a flown chunk, at once (one write, then flushed to the kernel)."""
        rows = list(rows)
        lines = [json.dumps(row) + '\n' for row in rows]
        with self.path.open('a') as f:
            start = f.tell()
            f.write(''.join(lines))
        for row, line in zip(rows, lines):
            if self.offsets[row['index']] < 0:
                self.offsets[row['index']] = start
                self._note_keys(row)
            start += len(line.encode())

    def names(self) -> list[str]:
        """Every key of the rows, in order of first appearance over the runs in index order."""
        return list(dict.fromkeys(k for keys, _ in sorted(self._keys.items(), key=lambda kv: kv[1]) for k in keys))

    def in_order(self) -> Iterator[dict[str, Any]]:
        """Every run's row, in index order. :raises ValueError: a run not flown."""
        missing = np.flatnonzero(self.offsets < 0)
        if len(missing):
            raise ValueError(f'{len(missing)} run(s) not flown, the first {missing[0]}')
        with self.path.open('rb') as f:
            for offset in self.offsets:
                f.seek(int(offset))
                yield json.loads(f.readline())
