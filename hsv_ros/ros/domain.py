"""ROS domain ids for isolated runs, leased: two runs on one machine never share a domain.

A run takes its domain with :func:`lease`: an exclusive ``flock`` on a file per id
(``domain-<id>.lock`` in :func:`lock_dir`), held for the run's life and freed by the
kernel when the process ends, however it ends. The user's choice (``--domain-id``,
or an exported ``ROS_DOMAIN_ID``) is honoured and refused with one line if another
run holds it; otherwise the first free id of ``FIRST..LAST`` is taken, starting at a
place that depends on the process id (so parallel starts rarely try the same ids).
Only hsv runs take leases: other ROS programs on the domain are not seen here (the
nodes detect them, :mod:`hsv_ros.ros.graph`). Within one process a chosen id may be
leased again (a test's context and the run it starts on the same domain); an id picked
automatically is never one this process holds.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

#: Domains handed out; 0 (everybody's default) is left alone.
FIRST, LAST = 1, 101
#: Valid ROS domain ids with Fast DDS's default port mapping.
MAX_DOMAIN_ID = 232
ENV = 'ROS_DOMAIN_ID'


class DomainError(RuntimeError):
    """No domain for the run: the one asked for is leased, or none is free; the text says which."""


def lock_dir() -> Path:
    """The user's runtime directory (``$XDG_RUNTIME_DIR/hsv_ros``), else ``<tmp>/hsv_ros-<uid>``."""
    runtime = os.environ.get('XDG_RUNTIME_DIR')
    base = Path(runtime) / 'hsv_ros' if runtime and Path(runtime).is_dir() else \
        Path(tempfile.gettempdir()) / f'hsv_ros-{os.getuid()}'
    base.mkdir(mode=0o700, parents=True, exist_ok=True)
    return base


#: Domain ids this process holds: ``[lock file descriptor, leases]``.
_HELD: dict[int, list[int]] = {}


class DomainLease:
    """A domain id held by this process until :meth:`release` (a context manager)."""

    def __init__(self, domain_id: int) -> None:
        self.domain_id = domain_id
        self._held = True

    def release(self) -> None:
        if not self._held:
            return
        self._held = False
        entry = _HELD[self.domain_id]
        entry[1] -= 1
        if not entry[1]:
            os.close(entry[0])  # closing drops the lock
            del _HELD[self.domain_id]

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.release()


def try_lease(domain_id: int, *, shared: bool = False) -> DomainLease | None:
    """The lease of ``domain_id``, or ``None`` if another run holds it.

    :param shared: a lease this process holds already may be taken again.
    """
    entry = _HELD.get(domain_id)
    if entry is not None:
        if not shared:
            return None
        entry[1] += 1
        return DomainLease(domain_id)
    fd = os.open(lock_dir() / f'domain-{domain_id}.lock', os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    _HELD[domain_id] = [fd, 1]
    return DomainLease(domain_id)


def chosen_domain_id(domain_id: int | None = None) -> int | None:
    """The user's choice: ``domain_id`` if given, else an exported ``ROS_DOMAIN_ID``, else ``None``.

    :raises DomainError: an id that is not a number in ``0..MAX_DOMAIN_ID``.
    """
    where = 'domain id'
    if domain_id is None:
        text = os.environ.get(ENV, '').strip()
        if not text:
            return None
        where = f'{ENV}={text!r}'
        try:
            domain_id = int(text)
        except ValueError:
            raise DomainError(f'{where}: not a number') from None
    if not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise DomainError(f'{where}: must be in 0..{MAX_DOMAIN_ID}, got {domain_id}')
    return domain_id


def lease(domain_id: int | None = None) -> DomainLease:
    """Lease the domain of a run (see the module docstring).

    :param domain_id: the user's choice (``--domain-id``); ``None``: ``ROS_DOMAIN_ID`` or a free one.
    :raises DomainError: the chosen id is leased by another run, or every id of the range is.
    """
    chosen = chosen_domain_id(domain_id)
    if chosen is not None:
        held = try_lease(chosen, shared=True)
        if held is None:
            raise DomainError(f'ROS domain {chosen} is in use by another hsv run '
                              f'(lock {lock_dir() / f"domain-{chosen}.lock"}); choose another one')
        return held
    span = LAST - FIRST + 1
    start = os.getpid() * 7 % span
    for i in range(span):
        held = try_lease(FIRST + (start + i) % span)
        if held is not None:
            return held
    raise DomainError(f'every ROS domain of {FIRST}..{LAST} is in use by another hsv run')


__all__ = ['ENV', 'FIRST', 'LAST', 'MAX_DOMAIN_ID', 'DomainError', 'DomainLease', 'chosen_domain_id', 'lease',
           'lock_dir', 'try_lease']
