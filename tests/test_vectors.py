"""Golden vectors written by the C++ encoder (firmware/sil/make_vectors.cpp,
`make test-data`): the Python codec must decode every one to the same fields,
re-encode it to the same bytes, and judge the mixed stream exactly as the C++
decoder did."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from host.link.protocol import (
    PROTOCOL_VERSION,
    FrameDecoder,
    Heading,
    Health,
    Hello,
    HelloRequest,
    NodeCounters,
    Reading,
    Status,
    encode_frame,
)

VECTORS = Path(__file__).parent / "vectors"
FRAMES = json.loads((VECTORS / "frames.json").read_text())["vectors"]
# HEALTH has vectors of its own: the coordinator sends it only once something was refused.
HEALTH = json.loads((VECTORS / "health.json").read_text())["vectors"]
# So has HEADING (firmware 2.1: a gyro node's heading after its READING).
HEADING = json.loads((VECTORS / "heading.json").read_text())["vectors"]
TYPE_CODES = {Reading: 1, Hello: 2, Status: 3, Health: 4, HelloRequest: 16}


def message_from(kind: str, fields: dict):
    if kind == "reading":
        return Reading(**fields)
    if kind == "hello":
        return Hello(**fields)
    if kind == "status":
        nodes = tuple(NodeCounters(**n) for n in fields["nodes"])
        return Status(**{**fields, "nodes": nodes})
    if kind == "health":
        return Health(**fields)
    if kind == "heading":
        return Heading(**fields)
    return HelloRequest()


def test_vectors_speak_this_protocol_version() -> None:
    assert json.loads((VECTORS / "frames.json").read_text())["protocol_version"] == \
        PROTOCOL_VERSION
    assert {v["type"] for v in FRAMES} == {"reading", "hello", "status", "hello_request"}


@pytest.mark.parametrize("vector", FRAMES + HEALTH + HEADING, ids=lambda v: v["name"])
def test_python_decodes_cpp_frame_to_same_fields(vector) -> None:
    decoder = FrameDecoder()
    [msg] = decoder.feed(bytes.fromhex(vector["wire_hex"]))
    expected = message_from(vector["type"], vector["fields"])
    assert msg == expected
    assert json.loads(json.dumps(asdict(msg))) == json.loads(json.dumps(vector["fields"]))


@pytest.mark.parametrize("vector", FRAMES + HEALTH + HEADING, ids=lambda v: v["name"])
def test_python_encoder_matches_cpp_bytes(vector) -> None:
    assert encode_frame(message_from(vector["type"], vector["fields"])).hex() == \
        vector["wire_hex"]


def test_mixed_stream_judged_like_the_cpp_decoder() -> None:
    expected = json.loads((VECTORS / "stream.json").read_text())
    stream = (VECTORS / "stream.bin").read_bytes()
    assert len(stream) == expected["bytes"]
    decoder = FrameDecoder()
    messages = [m for i in range(0, len(stream), 13) for m in decoder.feed(stream[i:i + 13])]
    st = decoder.stats
    got = {"frames_ok": st.frames_ok, "crc_failures": st.crc_failures,
           "malformed": st.malformed, "unknown_type": st.unknown_type,
           "version_mismatch": st.version_mismatch, "bytes_skipped": st.bytes_skipped}
    assert got == {k: expected[k] for k in got}
    assert [TYPE_CODES[type(m)] for m in messages] == expected["accepted_types"]
