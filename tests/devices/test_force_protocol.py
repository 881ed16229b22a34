from hypothesis import given, settings
from hypothesis import strategies as st

from sarco_gui.devices.force_protocol import FRAME_SIZE, FrameParser, crc16, encode_frame


def test_round_trip_and_units():
    f = encode_frame(7, 0, (1.5, -2.25, 0.001), (0.01, 0.0, -0.02))
    assert len(f) == FRAME_SIZE
    (w,) = FrameParser().feed(f)
    assert w.seq == 7 and abs(w.fy + 2.25) < 1e-6 and abs(w.tz + 0.02) < 1e-6


def test_crc16_known_value():
    assert crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE check value


def test_saturation_sets_the_status_bit():
    (w,) = FrameParser().feed(encode_frame(1, 0, (1e6, 0, 0), (0, 0, 0)))
    assert w.status & 0x01 and w.fx < 2200


@settings(max_examples=300)
@given(junk=st.lists(st.binary(max_size=80), min_size=6, max_size=6),
       chunk=st.integers(1, 64))
def test_frames_survive_interleaved_garbage(junk, chunk):
    frames = [encode_frame(i, 0, (i, 0, 0), (0, 0, 0)) for i in range(5)]
    stream = b"".join(j + f for j, f in zip(junk, frames + [b""], strict=False)) + junk[-1]
    p = FrameParser()
    got = []
    for i in range(0, len(stream), chunk):
        got += p.feed(stream[i:i + chunk])
        assert len(p._buf) <= 2 * FRAME_SIZE
    seqs = [w.seq for w in got]
    # every real frame is found (garbage could only fake one with a 1-in-65536 CRC match)
    assert all(i in seqs for i in range(5))


@settings(max_examples=300)
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise_or_grow(data):
    p = FrameParser()
    p.feed(data)
    assert len(p._buf) <= 2 * FRAME_SIZE
