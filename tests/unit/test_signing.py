"""MAVLink 2 signing's rules, driven with packets (no process): what the verifier of both sides
accepts and refuses. test_security.py flies them against attackers."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as m2

from gcs.mavlink.signing import Verifier, sign_outgoing, signing_timestamp

KEY = bytes(range(100, 132))


def test_verifier_rules():
    good = m2.MAVLink(None, 255, 190)
    sign_outgoing(good, KEY, 0)
    v = Verifier(KEY)
    parse = m2.MAVLink(None, 1, 1)

    def decode(buf: bytes):
        return parse.parse_buffer(buf)[0]

    cmd = decode(good.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(good))
    assert v.check(cmd) is None
    assert v.check(cmd) == "replayed or old signature timestamp"  # the same packet again
    plain = m2.MAVLink(None, 255, 190)
    assert (
        v.check(decode(plain.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(plain)))
        == "unsigned message"
    )
    assert v.check(decode(plain.heartbeat_encode(6, 8, 0, 0, 0).pack(plain))) is None
    wrong = m2.MAVLink(None, 255, 190)
    sign_outgoing(wrong, bytes(32), 0)
    forged = wrong.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(wrong)
    assert v.check(decode(forged)) == "bad signature"
    # a forged packet with a timestamp far ahead must not lock the genuine sender out
    wrong.signing.timestamp = signing_timestamp() + 10**9
    v.check(decode(wrong.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(wrong)))
    assert (
        v.check(decode(good.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(good)))
        is None
    )
    old = m2.MAVLink(None, 255, 191)
    sign_outgoing(old, KEY, 0)
    old.signing.timestamp = signing_timestamp() - 120 * 100_000  # two minutes ago
    stale = old.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(old)
    assert v.check(decode(stale)) == "stale signature timestamp"
    assert "KEY" not in repr(v) and KEY.hex() not in repr(v)
