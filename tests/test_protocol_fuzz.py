"""Hypothesis-driven fuzzing of the Python frame decoder: whatever arrives, a
frame is accepted only if it is byte-for-byte one that was sent, and the
frames after any damage are decoded again."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.link.protocol import (
    FrameDecoder,
    Hello,
    HelloRequest,
    NodeCounters,
    Reading,
    Status,
    encode_frame,
)

u8 = st.integers(0, 255)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)

readings = st.builds(Reading, u8, st.sampled_from(["target", "reference"]), u16, u32,
                     st.integers(-128, 127), u8, u32)
hellos = st.builds(Hello, u8, u8, u8, u8, u8,
                   st.lists(u8, min_size=6, max_size=6).map(
                       lambda b: ":".join(f"{x:02x}" for x in b)), u32, u32, st.integers(0, 2))
statuses = st.builds(Status, u32, u8, u32, u32, u32, st.lists(
    st.builds(NodeCounters, u8, u32, u32, u32, u32, u32), max_size=10).map(tuple))
messages = st.one_of(readings, hellos, statuses, st.just(HelloRequest()))


@settings(max_examples=300, deadline=None)
@given(st.lists(messages, min_size=1, max_size=8),
       st.lists(st.tuples(st.integers(0, 10_000), u8.filter(bool)), max_size=6),
       st.integers(1, 64))
@pytest.mark.slow
def test_corrupted_frames_never_accepted(sent, damage, chunk) -> None:
    originals = [encode_frame(m) for m in sent]
    frames = [bytearray(f) for f in originals]
    for where, delta in damage:
        k = where % len(frames)
        pos = (where // len(frames)) % (len(frames[k]) - 1)  # delimiters stay intact
        if frames[k][pos] ^ delta == 0:
            continue  # a new 0x00 would split the frame; tested elsewhere
        frames[k][pos] ^= delta
    damaged = {k for k, f in enumerate(frames) if f != originals[k]}  # flips may cancel out
    stream = b"".join(frames)
    decoder = FrameDecoder()
    got = [m for i in range(0, len(stream), chunk) for m in decoder.feed(stream[i:i + chunk])]
    # Every undamaged frame comes out, in order; nothing else does.
    assert got == [m for k, m in enumerate(sent) if k not in damaged]
    assert decoder.stats.crc_failures == len(damaged)


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600), messages, messages)
def test_resyncs_after_arbitrary_garbage(garbage, first, second) -> None:
    decoder = FrameDecoder()
    before = decoder.feed(garbage)
    assert len(before) <= len(garbage) // 5  # garbage can only hold whole valid frames
    # Wherever the garbage left the decoder, one delimiter puts it back in step.
    assert decoder.feed(b"\x00" + encode_frame(first) + encode_frame(second)) == [first, second]


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=1, max_size=300))
def test_random_bytes_between_delimiters_never_pass_crc_by_luck_unnoticed(noise) -> None:
    # Any accepted frame must re-encode to exactly the bytes it came from.
    stream = noise.replace(b"\x00", b"") + b"\x00"
    decoder = FrameDecoder()
    for msg in decoder.feed(stream):
        assert encode_frame(msg) == stream
