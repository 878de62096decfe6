"""Authenticated runs: every suite message carries a code only the run's own nodes can make.

DDS security (SROS2) is not available with these wheels and a message does not say who
sent it (:mod:`hsv_ros.ros.graph`), so any process on the domain could feed a run a
sample with a plausible stamp, under any node name. In an authenticated run every
node holds the run's secret key and every suite message carries a message
authentication code (MAC): HMAC-SHA256 truncated to :data:`MAC_BYTES` (128 bits),
keyed by the run's key, over

- the topic name (UTF-8), so that a sample of one topic cannot pass for another's;
- the stamp: the 8 CDR bytes of ``header.stamp`` (``int32 sec, uint32 nanosec``);
- the payload: every CDR byte after ``header.frame_id`` to the end of the message
  (``name``, ``position``, ``velocity``, ``effort``: the signal names and values).

The code travels in ``header.frame_id``, a field every JointState has and the suite
never used: ``hmac:`` and 32 hex digits (:data:`PREFIX`). A message whose frame_id
is not of that form is *unauthenticated*; one whose code is wrong is *badly
authenticated* (:data:`UNAUTHENTICATED`, :data:`BAD_CODE`). The recorder's word on
``/hsv/recorder/ready`` (``std_msgs/String``, one field) carries its code as a last
line ``hmac:<hex>`` over the topic name and the text before it (:meth:`Authenticator.sign_text`).
``/clock`` (``rosgraph_msgs/Clock``: a stamp and nothing else) has no field for one:
no node takes its inputs from it (the recorder's log times only).

A replayed sample (stamp and code copied from an earlier one of the same run) is
authentic and is refused by the stamp rules (:mod:`hsv_ros.ros.inputs`); a sample of
another run fails its code.

The key: ``hsv sil`` makes a fresh one per run (:func:`run_key`: a file of mode 0600
next to the domain lease, removed at the end); a node run alone reads the file named
by its parameter ``auth_key_file`` or, if that is empty, by the environment variable
``HSV_AUTH_KEY_FILE`` (:func:`read_key`). Without a key a node runs unauthenticated.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from hsv_ros.parameters import ConfigError
from hsv_ros.ros.domain import lock_dir

PARAMETER = 'auth_key_file'  #: the node parameter naming the key file
ENV = 'HSV_AUTH_KEY_FILE'  #: the environment variable naming it when the parameter is empty
MAC_BYTES = 16  #: HMAC-SHA256 truncated to 128 bits
PREFIX = b'hmac:'
HEX_DIGITS = 2 * MAC_BYTES
FRAME_ID_LENGTH = len(PREFIX) + HEX_DIGITS  #: characters of an authenticated ``header.frame_id``
MIN_KEY_BYTES = 16
_BLOCK = 64  #: SHA-256's block size
#: Messages of a topic a :class:`Signer` remembers as authentic, the latest: a recorder drains its readers on a
#: timer, several periods at a time (and the nodes of one process check what the others signed), so the last one
#: alone would miss most; 64 spans more periods than a drain does (:mod:`hsv_recorder_node.node`).
KNOWN = 64

#: Why a sample was dropped (keys of the nodes' refusal counts).
UNAUTHENTICATED, BAD_CODE = 'unauthenticated', 'bad code'

_U32_LE, _U32_BE = struct.Struct('<I'), struct.Struct('>I')
#: A JointState decoded: ``(stamp_ns, names, positions)`` (:meth:`hsv_ros.ros.messages.JointStateCodec.decode`).
Decoded = tuple[int, tuple[str, ...], tuple[float, ...]]
_FRAME_AT = 16  #: first character of frame_id: after the CDR header (4), the stamp (8) and its length (4)
CODE_AT, CODE_END = _FRAME_AT + len(PREFIX), _FRAME_AT + FRAME_ID_LENGTH  #: the hex digits in a JointState
#: First payload byte of an authenticated JointState: frame_id and its NUL, aligned to 4 (from the header's end).
PAYLOAD_AT = 4 + (_FRAME_AT + FRAME_ID_LENGTH + 1 - 4 + 3) // 4 * 4


class AuthError(ConfigError):
    """A key file that cannot be used; the text names the file and why (one line, exit code 2)."""


def read_key(path: str | os.PathLike[str]) -> bytes:
    """The key in file ``path``: its bytes, surrounding whitespace stripped.

    :raises AuthError: unreadable, empty (or shorter than :data:`MIN_KEY_BYTES`), or
        readable or writable by anyone but its owner (the mode is in the message).
    """
    try:
        with open(path, 'rb') as f:
            mode = os.fstat(f.fileno()).st_mode
            key = f.read().strip()
    except OSError as exc:
        raise AuthError(f'auth key file {path}: cannot read it: {exc.strerror or exc}') from None
    if not stat.S_ISREG(mode):
        raise AuthError(f'auth key file {path}: not a regular file')
    if mode & 0o077:
        raise AuthError(f'auth key file {path}: mode {stat.S_IMODE(mode):04o} lets others read or write it; '
                        f'it must be 0600 (chmod 600 {path})')
    if not key:
        raise AuthError(f'auth key file {path}: empty')
    if len(key) < MIN_KEY_BYTES:
        raise AuthError(f'auth key file {path}: {len(key)} bytes, a key needs at least {MIN_KEY_BYTES}')
    return key


def write_key(path: str | os.PathLike[str]) -> Path:
    """A fresh random key (32 bytes, as 64 hex digits) in a new file of mode 0600 at ``path``.

    :raises FileExistsError: ``path`` exists.
    """
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o600)
    with os.fdopen(fd, 'w') as f:
        f.write(secrets.token_hex(32) + '\n')
    return Path(path)


@contextmanager
def run_key(domain_id: int) -> Iterator[Path]:
    """A fresh key file for the run on ``domain_id``, next to its lease, removed at the end.

    ``domain-<id>.key`` in :func:`hsv_ros.ros.domain.lock_dir`; the caller holds the
    domain's lease, so no other run writes that name (a stale file of a run that was
    killed is replaced).
    """
    path = lock_dir() / f'domain-{domain_id}.key'
    path.unlink(missing_ok=True)
    write_key(path)
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)


class Signer:
    """Makes the codes of one topic: HMAC-SHA256 (RFC 2104) with the topic name fed in once.

    HMAC(K, m) = H((K ^ opad) || H((K ^ ipad) || m)), computed from two SHA-256 states
    prepared once (the inner one has the topic name in it already) and copied per
    message: 1.7 us a message against 3.0 us for copying an ``hmac`` object
    (measured, ``bench/checks.py``); the same bytes (``tests/test_auth.py``).
    """

    def __init__(self, key: bytes, topic: str) -> None:
        self.topic = topic
        if len(key) > _BLOCK:
            key = hashlib.sha256(key).digest()
        key = key.ljust(_BLOCK, b'\0')
        self._inner = hashlib.sha256(bytes(b ^ 0x36 for b in key))
        self._inner.update(topic.encode())
        self._outer = hashlib.sha256(bytes(b ^ 0x5C for b in key))
        # The latest messages of the topic signed or found authentic here (at most KNOWN, oldest first), each with
        # what it decodes to when a codec of this process made it: the same bytes need no HMAC, and no decoding.
        # Only authentic bytes get in, so a stranger cannot fill it.
        self._known: dict[bytes, Decoded | None] = {}
        #: Other nodes of this process use this signer too (:func:`authenticator`): its codecs keep what they made
        #: each message from, for theirs to take (:meth:`made`). A node alone in its process keeps nothing.
        self.shared = False

    def _remember(self, data: bytes, decoded: Decoded | None) -> None:
        known = self._known
        known[data] = decoded
        if len(known) > KNOWN:
            del known[next(iter(known))]

    def signed(self, data: bytes, decoded: Decoded | None = None) -> bytes:
        """``data``, a message this signer just signed, remembered as authentic.

        :param decoded: what :meth:`~hsv_ros.ros.messages.JointStateCodec.decode` gives for ``data`` (its codec
            made it from these: a well-formed JointState ending where its bytes end), for :meth:`made`.
        """
        self._remember(data, decoded)
        return data

    def made(self, data: bytes) -> Decoded | None:
        """What ``data`` decodes to when a codec of this process signed it here (and it is among the :data:`KNOWN`
        latest): ``(stamp_ns, names, positions)``; else ``None`` (check and decode it).

        In one process the nodes share the signers (:func:`authenticator`), so a node or the recorder taking a
        sample another node of the process made neither computes its code nor decodes it.
        """
        return self._known.get(data) if self.shared else None

    def code(self, *parts: bytes | bytearray | memoryview) -> bytes:
        """``PREFIX`` and the hex of the truncated HMAC over the topic name and ``parts``."""
        return PREFIX + self.hex_code(*parts)

    def hex_code(self, *parts: bytes | bytearray | memoryview) -> bytes:
        """The hex digits of :meth:`code` (a JointState's codec writes them after the prefix its template holds:
        in the running suite a code costs 7-8 us with the caches cold, against 2.4 us in a loop, and every
        Python step counts, ``bench/checks.py``)."""
        inner = self._inner.copy()
        for part in parts:
            inner.update(part)
        outer = self._outer.copy()
        outer.update(inner.digest())
        return outer.hexdigest()[:HEX_DIGITS].encode()

    def check(self, data: bytes) -> str | None:
        """``None`` if serialized JointState ``data`` carries this topic's right code, else why not.

        The bytes of the :data:`KNOWN` latest messages signed or found authentic here pass on
        a look-up (their hash, about 0.2 us): in one process the nodes share an
        :class:`Authenticator` (:func:`authenticator`), so a sample signed by one and checked by
        the others and by the recorder, which takes several periods' samples at a time, costs
        one HMAC, not four.
        """
        if len(data) < PAYLOAD_AT:
            return UNAUTHENTICATED
        length = (_U32_LE if data[1] == 1 else _U32_BE).unpack_from(data, 12)[0]
        if length != FRAME_ID_LENGTH + 1 or not data.startswith(PREFIX, _FRAME_AT):
            return UNAUTHENTICATED  # before the look-up: a stranger's flood of bytes without a code costs no hash
        if data in self._known:
            return None
        view = memoryview(data)
        if not hmac.compare_digest(self.hex_code(view[4:12], view[PAYLOAD_AT:]), view[CODE_AT:CODE_END]):
            return BAD_CODE
        self._remember(data, None)
        return None


class Authenticator:
    """The run's key: a :class:`Signer` per topic, and the codes of text messages."""

    def __init__(self, key: bytes) -> None:
        self._key = key
        self._signers: dict[str, Signer] = {}
        self.shared = False  #: more than one node of this process holds it (:func:`authenticator`)

    def signer(self, topic: str) -> Signer:
        if topic not in self._signers:
            signer = self._signers[topic] = Signer(self._key, topic)
            signer.shared = self.shared
        return self._signers[topic]

    def share(self) -> None:
        """Another node of this process holds it now: its signers keep what their codecs made (:meth:`Signer.made`)."""
        self.shared = True
        for signer in self._signers.values():
            signer.shared = True

    def check(self, topic: str, data: bytes) -> str | None:
        """``None`` for a JointState of ``topic`` with the right code, else why not (:data:`UNAUTHENTICATED`,
        :data:`BAD_CODE`)."""
        return self.signer(topic).check(data)

    def sign_text(self, topic: str, text: str) -> str:
        """``text`` with a last line holding its code."""
        return f'{text}\n{self.signer(topic).code(text.encode()).decode()}'

    def open_text(self, topic: str, text: str) -> tuple[str, str | None]:
        """``(text without its code line, None)`` if the code is right, else ``(text, why not)``."""
        body, _, last = text.rpartition('\n')
        if not last.startswith(PREFIX.decode()):
            return text, UNAUTHENTICATED
        right = hmac.compare_digest(self.signer(topic).code(body.encode()), last.encode())
        return (body, None) if right else (text, BAD_CODE)


def strip_code(text: str) -> str:
    """A text message without a last code line (what a node without a key reads)."""
    body, _, last = text.rpartition('\n')
    return body if last.startswith(PREFIX.decode()) else text


def key_file(parameter_value: str) -> str:
    """The key file a node uses: its parameter, else :data:`ENV`, else ``''`` (unauthenticated)."""
    return parameter_value or os.environ.get(ENV, '')


#: One authenticator per key in this process, shared by its nodes (see :meth:`Signer.check`).
_SHARED: dict[bytes, Authenticator] = {}


def authenticator(path: str) -> Authenticator | None:
    """The authenticator of key file ``path`` (one per key in a process), or ``None`` for ``''``.

    :raises AuthError: as :func:`read_key`.
    """
    if not path:
        return None
    key = read_key(path)
    if key in _SHARED:
        _SHARED[key].share()
    else:
        _SHARED[key] = Authenticator(key)
    return _SHARED[key]


__all__ = ['BAD_CODE', 'ENV', 'FRAME_ID_LENGTH', 'KNOWN', 'MAC_BYTES', 'PARAMETER', 'PAYLOAD_AT', 'PREFIX',
           'UNAUTHENTICATED', 'AuthError', 'Authenticator', 'Decoded', 'Signer', 'authenticator', 'key_file',
           'read_key', 'run_key', 'strip_code', 'write_key']
