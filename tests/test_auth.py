"""Authenticated runs (hsv_ros/ros/auth.py): the key file, the codes, and what they cover."""
from __future__ import annotations

import hashlib
import hmac
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from hsv_ros import signals
from hsv_ros.ros import auth

STATE = [4590.3, 33528.0, 0.0, 0.02, 0.0, 0.02, 0.001, 0.2, 0.0]


def test_a_written_key_is_read_back_and_bad_key_files_are_refused_in_one_line(tmp_path: Path) -> None:
    key = auth.write_key(tmp_path / 'key')
    assert (key.stat().st_mode & 0o777) == 0o600 and len(auth.read_key(key)) == 64
    empty, wide, short = tmp_path / 'empty', tmp_path / 'wide', tmp_path / 'short'
    empty.write_text('\n')
    wide.write_text('x' * 64)
    short.write_text('abc')
    for path in (empty, short):
        path.chmod(0o600)
    wide.chmod(0o644)
    for path, says in ((tmp_path / 'missing', 'cannot read it: No such file or directory'), (empty, 'empty'),
                       (wide, 'mode 0644 lets others read or write it; it must be 0600'),
                       (short, '3 bytes, a key needs at least 16'), (tmp_path, 'cannot read it')):
        with pytest.raises(auth.AuthError) as caught:
            auth.read_key(path)
        text = str(caught.value)
        assert text == f'auth key file {path}: {says}' or text.startswith(f'auth key file {path}: {says}'), text
        assert '\n' not in text


def test_a_run_key_lives_next_to_the_domain_lease_and_goes_with_the_run() -> None:
    from hsv_ros.ros.domain import lock_dir

    with auth.run_key(233) as path:
        assert path == lock_dir() / 'domain-233.key' and (path.stat().st_mode & 0o777) == 0o600
        first = auth.read_key(path)
    assert not path.exists()
    with auth.run_key(233) as path:
        assert auth.read_key(path) != first  # fresh each run
    assert not path.exists()


@pytest.mark.parametrize('key', [b'k' * 16, b'x' * 64, b'y' * 100], ids=['short', 'block', 'long'])
def test_the_code_is_hmac_sha256_over_topic_stamp_and_payload_truncated_to_128_bits(key: bytes) -> None:
    signer = auth.Signer(key, '/hsv/state')
    want = hmac.new(key, b'/hsv/state' + b'stamp' + b'payload', hashlib.sha256).digest()[:16]
    assert signer.code(b'stamp', b'payload') == b'hmac:' + want.hex().encode()


@pytest.mark.ros
def test_a_signed_message_passes_and_any_change_fails() -> None:
    """Another key, topic, stamp, name or value; a frame_id of another form; the codec still decodes it."""
    from hsv_ros.ros.messages import JointStateCodec

    run, other = auth.Authenticator(os.urandom(32)), auth.Authenticator(os.urandom(32))
    data = JointStateCodec(signals.STATE, run.signer(signals.TOPIC_STATE)).encode(20_000_000, STATE)
    assert run.check(signals.TOPIC_STATE, data) is None
    assert JointStateCodec().decode(data) == (20_000_000, signals.STATE, tuple(STATE))
    assert other.check(signals.TOPIC_STATE, data) == auth.BAD_CODE
    assert run.check(signals.TOPIC_REFERENCE, data) == auth.BAD_CODE
    for at in (5, auth.PAYLOAD_AT + 12, len(data) - 3):  # stamp, a name, the last value
        changed = bytearray(data)
        changed[at] ^= 1
        assert run.check(signals.TOPIC_STATE, bytes(changed)) == auth.BAD_CODE, at
    plain = JointStateCodec(signals.STATE).encode(20_000_000, STATE)
    assert run.check(signals.TOPIC_STATE, plain) == auth.UNAUTHENTICATED
    assert run.check(signals.TOPIC_STATE, b'\x00\x01') == auth.UNAUTHENTICATED


@pytest.mark.ros
def test_the_latest_authentic_messages_pass_without_an_hmac_and_the_memory_is_bounded(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A recorder checks several periods' samples at a time (its drain timer): the KNOWN latest signed or checked
    here pass on a look-up; an older one costs an HMAC again (and passes); a changed byte never passes."""
    from hsv_ros.ros.messages import JointStateCodec

    run = auth.Authenticator(os.urandom(32))
    signer = run.signer(signals.TOPIC_STATE)
    codec = JointStateCodec(signals.STATE, signer)
    sent = [codec.encode(k * 10_000_000, STATE) for k in range(auth.KNOWN + 10)]
    hmacs: list[int] = []
    hex_code = signer.hex_code

    def counted(*parts: bytes | bytearray | memoryview) -> bytes:
        hmacs.append(1)
        return hex_code(*parts)
    monkeypatch.setattr(signer, 'hex_code', counted)
    assert all(run.check(signals.TOPIC_STATE, data) is None for data in sent[10:]) and not hmacs
    assert len(signer._known) == auth.KNOWN
    assert run.check(signals.TOPIC_STATE, sent[0]) is None and len(hmacs) == 1  # forgotten: checked again
    assert len(signer._known) == auth.KNOWN
    changed = bytearray(sent[-1])
    changed[-3] ^= 1
    assert run.check(signals.TOPIC_STATE, bytes(changed)) == auth.BAD_CODE and len(hmacs) == 2
    assert run.check(signals.TOPIC_STATE, bytes(changed)) == auth.BAD_CODE  # a bad one is never remembered


def test_a_text_word_carries_its_code_on_a_last_line() -> None:
    run = auth.Authenticator(os.urandom(32))
    word = '/hsv/state 0a0b\n/clock 0c0d'
    signed = run.sign_text('/hsv/recorder/ready', word)
    assert run.open_text('/hsv/recorder/ready', signed) == (word, None)
    assert auth.strip_code(signed) == word and auth.strip_code(word) == word
    assert run.open_text('/hsv/recorder/ready', word)[1] == auth.UNAUTHENTICATED
    assert run.open_text('/hsv/recorder/ready', signed.replace('0a0b', '0a0c'))[1] == auth.BAD_CODE
    assert run.open_text('/hsv/other', signed)[1] == auth.BAD_CODE


@pytest.mark.ros
def test_nodes_of_one_process_take_what_another_made_without_decoding_it_and_a_node_alone_keeps_nothing(
        tmp_path: Path) -> None:
    """Two holders of one key file in a process share its authenticator: a message one codec made comes back as
    exactly what decoding it gives; alone in its process (a node process) a signer keeps no decoded values."""
    from hsv_ros.ros.messages import JointStateCodec

    key = auth.write_key(tmp_path / 'key')
    first = auth.authenticator(str(key))
    assert first is not None and not first.shared
    alone = JointStateCodec(signals.STATE, first.signer(signals.TOPIC_STATE)).encode(10_000_000, STATE)
    assert first.signer(signals.TOPIC_STATE).made(alone) is None and first.check(signals.TOPIC_STATE, alone) is None
    second = auth.authenticator(str(key))
    assert second is first and first.shared and first.signer(signals.TOPIC_STATE).shared
    values = [1, 2.5, np.float64(-0.0), 1e308, 3, 0.1, 2.0 ** 60 + 1, -7.25, 4]  # not all Python floats
    data = JointStateCodec(signals.STATE, first.signer(signals.TOPIC_STATE)).encode(20_000_000, values)
    made = second.signer(signals.TOPIC_STATE).made(data)
    decoded = JointStateCodec().decode(data)
    assert made == decoded and all(type(v) is float for v in made[2])
    assert [struct.pack('<d', v) for v in made[2]] == [struct.pack('<d', v) for v in decoded[2]]  # bit for bit
    assert second.signer(signals.TOPIC_STATE).made(alone) is None  # checked, not made here
    assert second.signer(signals.TOPIC_REFERENCE).shared  # a signer made after the sharing shares too
