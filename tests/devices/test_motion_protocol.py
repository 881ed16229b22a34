import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sarco_gui.devices.motion_protocol import (
    MAX_LINE,
    LineFramer,
    Reply,
    Status,
    crc8,
    encode,
    parse_line,
)
from sarco_gui.errors import ProtocolError

STATUS = "!S 17 1234 150.000 120.500 -40.000 2.250 0.000 -1.000 1.200 0.000 7 NONE"


def test_round_trips():
    st = parse_line(encode(STATUS))
    assert isinstance(st, Status) and st.tick == 17 and st.theta_deg == -40.0
    assert st.flag("enabled") and st.flag("homed") and st.flag("moving") and not st.flag("fault")
    r = parse_line(encode("#12 OK sarco-mc-sim 1.0"))
    assert isinstance(r, Reply) and r.ok and r.seq == 12 and r.message == "sarco-mc-sim 1.0"
    e = parse_line(encode("#3 ERR LIMIT theta=80 outside -60..60"))
    assert not e.ok and e.error_code == "LIMIT" and "outside" in e.message
    c = parse_line(encode("#4 MOVE theta=-40.0000"))
    assert c.name == "MOVE" and c.args == ("theta=-40.0000",)


def test_crc_known_value():
    assert crc8(b"123456789") == 0xF4  # CRC-8/SMBUS check value


@settings(max_examples=300)
@given(pos=st.integers(0, len(STATUS) + 2), byte=st.integers(0, 255))
def test_any_single_byte_corruption_is_detected(pos, byte):
    good = bytearray(encode(STATUS)[:-1])
    if byte == good[pos] or pos == 0:
        return
    good[pos] = byte
    with pytest.raises(ProtocolError):
        parse_line(bytes(good))


@settings(max_examples=500)
@given(st.binary(max_size=300))
def test_garbage_raises_protocol_error_only(data):
    try:
        parse_line(data)
    except ProtocolError:
        pass


@settings(max_examples=200)
@given(garbage=st.lists(st.binary(max_size=400), max_size=5), cuts=st.lists(st.integers(1, 50),
       max_size=20))
def test_framer_recovers_good_lines_between_garbage(garbage, cuts):
    good = [encode(f"#{i} OK") for i in range(5)]
    stream = b""
    for i, g in enumerate(good):
        junk = (garbage[i] if i < len(garbage) else b"").replace(b"\n", b"")
        stream += junk + b"\n" + g
    framer = LineFramer()
    out, pos = [], 0
    for c in cuts + [len(stream)]:
        out += framer.feed(stream[pos:pos + c])
        pos += c
    out += framer.feed(stream[pos:])
    assert len(framer._buf) <= MAX_LINE
    parsed = []
    for line in out:
        try:
            parsed.append(parse_line(line))
        except ProtocolError:
            pass
    assert [p.seq for p in parsed if isinstance(p, Reply)] == list(range(5))


def test_overlong_line_is_dropped_and_counted():
    f = LineFramer()
    assert f.feed(b"x" * 500) == []  # no newline yet: dropped, and the rest skipped
    assert f.overflows == 1
    # the tail of the long line is skipped up to its newline; the next line comes through
    assert f.feed(b"y" * 10 + b"\n" + encode("#1 OK")) == [encode("#1 OK").rstrip(b"\n")]
    assert f.feed(b"\n") == []
