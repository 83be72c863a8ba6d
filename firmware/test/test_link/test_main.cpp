// Native unit tests of the wire formats: CRC, COBS, frames, resync, ring, timing.
#include <string.h>
#include <unity.h>

#include "rssilink.h"

using namespace rssilink;

void setUp(void) {}
void tearDown(void) {}

namespace {

uint32_t rng_state = 12345;
uint32_t next_random() {
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

Reading sample_reading() { return Reading{3, kRoleReference, 65535, 123456789u, -57, 0x03, 42}; }

Hello sample_hello() {
    return Hello{1, 2, 3, kProtocolVersion, 11, kHelloRequest, {0x02, 0x52, 0x53, 0x53, 0x49, 0xFE},
                 0xDEADBEEFu, 115200};
}

Status max_status() {
    Status s{};
    s.coord_ms = 0xFFFFFFFFu;
    s.channel = 13;
    s.ring_overflows = 1;
    s.serial_overflows = 0x01000000u;
    s.rejected = 0xFFu;
    s.node_count = kMaxNodes;
    for (uint8_t i = 0; i < kMaxNodes; ++i) {
        s.nodes[i] = NodeCounters{i, 0xFFFFFFFFu, 0x80000000u, i, 0u, 0x00FF00FFu};
    }
    return s;
}

struct Wire {
    uint8_t bytes[kMaxWireFrame];
    size_t len;
};

Wire wire_of(uint8_t type) {
    Wire w{};
    uint8_t empty = 0;
    switch (type) {
        case kMsgReading: w.len = encode_frame(sample_reading(), w.bytes, sizeof w.bytes); break;
        case kMsgHello: w.len = encode_frame(sample_hello(), w.bytes, sizeof w.bytes); break;
        case kMsgStatus: w.len = encode_frame(max_status(), w.bytes, sizeof w.bytes); break;
        default: w.len = encode_frame(kMsgHelloRequest, &empty, 0, w.bytes, sizeof w.bytes); break;
    }
    return w;
}

// Feed bytes; return how many frames were accepted.
int feed_all(FrameDecoder& d, const uint8_t* data, size_t len) {
    int accepted = 0;
    for (size_t i = 0; i < len; ++i) accepted += d.feed(data[i]) ? 1 : 0;
    return accepted;
}

const uint8_t kAllTypes[] = {kMsgReading, kMsgHello, kMsgStatus, kMsgHelloRequest};

}  // namespace

void test_crc_check_value() {
    const uint8_t text[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    TEST_ASSERT_EQUAL_HEX16(0x29B1, crc16(text, sizeof text));
    // Continuing a CRC equals computing it in one go.
    TEST_ASSERT_EQUAL_HEX16(0x29B1, crc16_update(crc16(text, 4), text + 4, 5));
}

void test_cobs_round_trip_all_lengths() {
    uint8_t in[600], enc[620], dec[620];
    for (size_t len = 0; len <= 600; ++len) {
        for (size_t i = 0; i < len; ++i) {
            const uint32_t r = next_random();
            in[i] = (r % 5 == 0) ? 0 : static_cast<uint8_t>(r >> 8);
        }
        if (len % 3 == 0) memset(in, 0x55, len);  // long zero-free runs hit the 254 rule
        const size_t n = cobs_encode(in, len, enc, sizeof enc);
        TEST_ASSERT_TRUE(n > 0 && n <= cobs_max_encoded(len));
        TEST_ASSERT_TRUE(memchr(enc, 0, n) == nullptr);
        size_t got = 0;
        TEST_ASSERT_TRUE(cobs_decode(enc, n, dec, sizeof dec, &got));
        TEST_ASSERT_EQUAL(len, got);
        if (len > 0) TEST_ASSERT_EQUAL_MEMORY(in, dec, len);  // Unity fails a 0-byte compare
    }
}

void test_cobs_encode_refuses_small_buffer() {
    uint8_t in[10] = {1, 2, 3}, out[10];
    TEST_ASSERT_EQUAL(0, cobs_encode(in, 10, out, 10));
}

void test_cobs_decode_rejects_overrun() {
    // The last code byte claims more bytes than follow: only damage does that,
    // even when the bytes themselves would decode to the original frame.
    const uint8_t bad[] = {0x03, 0x11, 0x22, 0x05, 0x33};
    uint8_t out[16];
    size_t n = 0;
    TEST_ASSERT_FALSE(cobs_decode(bad, sizeof bad, out, sizeof out, &n));
    const uint8_t good[] = {0x03, 0x11, 0x22, 0x02, 0x33};
    TEST_ASSERT_TRUE(cobs_decode(good, sizeof good, out, sizeof out, &n));
    TEST_ASSERT_EQUAL(4, n);
    TEST_ASSERT_FALSE(cobs_decode(good, sizeof good, out, 3, &n));  // too small
}

void test_round_trip_every_message() {
    FrameDecoder d;
    Wire w = wire_of(kMsgReading);
    TEST_ASSERT_EQUAL(1, feed_all(d, w.bytes, w.len));
    TEST_ASSERT_EQUAL(kMsgReading, d.type());
    Reading r{};
    TEST_ASSERT_TRUE(d.take(&r));
    const Reading want = sample_reading();
    TEST_ASSERT_EQUAL(want.node_id, r.node_id);
    TEST_ASSERT_EQUAL(want.role, r.role);
    TEST_ASSERT_EQUAL(want.seq, r.seq);
    TEST_ASSERT_EQUAL(want.node_ms, r.node_ms);
    TEST_ASSERT_EQUAL(want.rssi_dbm, r.rssi_dbm);
    TEST_ASSERT_EQUAL(want.flags, r.flags);
    TEST_ASSERT_EQUAL(want.coord_ms, r.coord_ms);

    w = wire_of(kMsgHello);
    TEST_ASSERT_EQUAL(1, feed_all(d, w.bytes, w.len));
    Hello h{};
    TEST_ASSERT_TRUE(d.take(&h));
    const Hello hw = sample_hello();
    TEST_ASSERT_EQUAL_MEMORY(&hw.mac, &h.mac, 6);
    TEST_ASSERT_EQUAL(hw.coord_ms, h.coord_ms);
    TEST_ASSERT_EQUAL(hw.baud, h.baud);
    TEST_ASSERT_EQUAL(hw.reason, h.reason);
    TEST_ASSERT_EQUAL(hw.channel, h.channel);
    TEST_ASSERT_EQUAL(hw.fw_patch, h.fw_patch);

    w = wire_of(kMsgStatus);
    TEST_ASSERT_EQUAL(1, feed_all(d, w.bytes, w.len));
    Status s{};
    TEST_ASSERT_TRUE(d.take(&s));
    const Status sw = max_status();
    TEST_ASSERT_EQUAL(sw.node_count, s.node_count);
    TEST_ASSERT_EQUAL(sw.serial_overflows, s.serial_overflows);
    for (size_t i = 0; i < kMaxNodes; ++i) {
        TEST_ASSERT_EQUAL(sw.nodes[i].node_id, s.nodes[i].node_id);
        TEST_ASSERT_EQUAL(sw.nodes[i].received, s.nodes[i].received);
        TEST_ASSERT_EQUAL(sw.nodes[i].missed, s.nodes[i].missed);
    }

    w = wire_of(kMsgHelloRequest);
    TEST_ASSERT_EQUAL(1, feed_all(d, w.bytes, w.len));
    TEST_ASSERT_EQUAL(kMsgHelloRequest, d.type());
    TEST_ASSERT_EQUAL(0, d.body_len());
    TEST_ASSERT_EQUAL(4, d.counters().frames_ok);
    TEST_ASSERT_EQUAL(0, d.counters().bytes_skipped);
}

void test_node_packet_round_trip_and_rejects() {
    const NodePacket p{7, kRoleTarget, 513, 0x01020304u, -90, kFlagBoot | kFlagAssociated};
    uint8_t b[kNodePacketSize];
    encode_packet(p, b);
    NodePacket q{};
    TEST_ASSERT_TRUE(decode_packet(b, sizeof b, &q));
    TEST_ASSERT_EQUAL(p.seq, q.seq);
    TEST_ASSERT_EQUAL(p.node_ms, q.node_ms);
    TEST_ASSERT_EQUAL(p.rssi_dbm, q.rssi_dbm);
    TEST_ASSERT_FALSE(decode_packet(b, sizeof b - 1, &q));
    b[0] = kLinkVersion + 1;
    TEST_ASSERT_FALSE(decode_packet(b, sizeof b, &q));
}

// Every position, every one of the 255 wrong values: never accepted, and the
// frame after it always survives.
void test_every_single_byte_corruption_rejected() {
    for (uint8_t type : kAllTypes) {
        const Wire good = wire_of(type);
        for (size_t pos = 0; pos + 1 < good.len; ++pos) {  // the delimiter stays
            for (int delta = 1; delta < 256; ++delta) {
                Wire bad = good;
                bad.bytes[pos] = static_cast<uint8_t>(bad.bytes[pos] ^ delta);
                FrameDecoder d;
                TEST_ASSERT_EQUAL(0, feed_all(d, bad.bytes, bad.len));
                if (bad.bytes[pos] != 0) TEST_ASSERT_EQUAL(1, d.counters().crc_failures);
                TEST_ASSERT_EQUAL(1, feed_all(d, good.bytes, good.len));
            }
        }
    }
}

void test_every_truncation_rejected() {
    for (uint8_t type : kAllTypes) {
        const Wire good = wire_of(type);
        for (size_t keep = 1; keep + 1 < good.len; ++keep) {
            FrameDecoder d;
            uint8_t cut[kMaxWireFrame];
            memcpy(cut, good.bytes, keep);
            cut[keep] = kDelimiter;
            TEST_ASSERT_EQUAL(0, feed_all(d, cut, keep + 1));
            TEST_ASSERT_EQUAL(1, d.counters().crc_failures + d.counters().malformed);
            TEST_ASSERT_EQUAL(keep, d.counters().bytes_skipped);
            TEST_ASSERT_EQUAL(1, feed_all(d, good.bytes, good.len));
        }
    }
}

void test_resync_after_arbitrary_garbage() {
    const Wire good = wire_of(kMsgReading);
    uint8_t garbage[700];
    for (int round = 0; round < 2000; ++round) {
        const size_t len = next_random() % sizeof garbage;
        for (size_t i = 0; i < len; ++i) garbage[i] = static_cast<uint8_t>(next_random());
        FrameDecoder d;
        feed_all(d, garbage, len);
        const uint8_t delim = kDelimiter;
        feed_all(d, &delim, 1);  // garbage ends somewhere; the next 0x00 resyncs
        TEST_ASSERT_EQUAL(1, feed_all(d, good.bytes, good.len));
        TEST_ASSERT_EQUAL(1, d.counters().frames_ok + 0 * d.counters().crc_failures);
    }
}

void test_oversize_frame_is_skipped_to_next_delimiter() {
    FrameDecoder d;
    uint8_t junk[1000];
    memset(junk, 0x41, sizeof junk);
    TEST_ASSERT_EQUAL(0, feed_all(d, junk, sizeof junk));
    const Wire good = wire_of(kMsgHello);
    // The hello's own bytes end the junk frame at its delimiter, so it is lost
    // too; the one after it is decoded.
    TEST_ASSERT_EQUAL(0, feed_all(d, good.bytes, good.len));
    TEST_ASSERT_EQUAL(1, d.counters().malformed);
    TEST_ASSERT_EQUAL(sizeof junk + good.len - 1, d.counters().bytes_skipped);
    TEST_ASSERT_EQUAL(1, feed_all(d, good.bytes, good.len));
}

void test_max_size_frames() {
    uint8_t body[kMaxBodySize + 1];
    memset(body, 0, sizeof body);  // all zeros: the most COBS code bytes
    uint8_t out[kMaxWireFrame + 8];
    const size_t n = encode_frame(0x7E, body, kMaxBodySize, out, sizeof out);
    TEST_ASSERT_TRUE(n > 0 && n <= kMaxWireFrame);
    FrameDecoder d;
    feed_all(d, out, n);
    TEST_ASSERT_EQUAL(1, d.counters().unknown_type);  // decoded to the end, CRC good
    memset(body, 0xA5, sizeof body);                  // no zeros: the 254-byte block rule
    const size_t m = encode_frame(kMsgStatus, body, kMaxBodySize, out, sizeof out);
    TEST_ASSERT_EQUAL(kMaxWireFrame, m);
    TEST_ASSERT_EQUAL(1, feed_all(d, out, m));
    TEST_ASSERT_EQUAL(kMaxBodySize, d.body_len());
    Status s{};
    TEST_ASSERT_FALSE(d.take(&s));  // right size, impossible node count
    TEST_ASSERT_EQUAL(1, d.counters().malformed);
    TEST_ASSERT_EQUAL(0, encode_frame(kMsgStatus, body, kMaxBodySize + 1, out, sizeof out));
    const Wire w = wire_of(kMsgStatus);
    TEST_ASSERT_EQUAL(1, feed_all(d, w.bytes, w.len));
    TEST_ASSERT_TRUE(d.take(&s));
}

void test_version_mismatch_counted() {
    uint8_t body[kReadingBodySize];
    encode_body(sample_reading(), body);
    uint8_t out[kMaxWireFrame];
    const size_t n = encode_frame(kMsgReading, body, sizeof body, out, sizeof out, 2);
    FrameDecoder d;
    TEST_ASSERT_EQUAL(0, feed_all(d, out, n));
    TEST_ASSERT_EQUAL(1, d.counters().version_mismatch);
}

void test_ring_overflow_counted_and_fifo_kept() {
    RingBuffer<uint16_t, 8> ring;
    for (uint16_t i = 0; i < 11; ++i) ring.push(i);
    TEST_ASSERT_EQUAL(8, ring.size());
    TEST_ASSERT_EQUAL(3, ring.overflows());
    uint16_t v = 0;
    for (uint16_t i = 0; i < 8; ++i) {
        TEST_ASSERT_TRUE(ring.pop(&v));
        TEST_ASSERT_EQUAL(i, v);  // the oldest items were kept, the new ones dropped
    }
    TEST_ASSERT_FALSE(ring.pop(&v));
    TEST_ASSERT_TRUE(ring.claim() != nullptr);
    ring.commit();
    TEST_ASSERT_EQUAL(1, ring.size());
}

void test_scheduler_is_drift_free() {
    PeriodicDeadline sched(50);
    const uint32_t start = 0xFFFFF000u;  // crosses the 32-bit wrap
    sched.start(start);
    uint32_t now = start, served = 0, calls = 0;
    while (served < 10000) {
        now += 1 + next_random() % 7;  // loop() runs late by a jittery amount
        const uint32_t passed = sched.poll(now);
        if (passed) {
            TEST_ASSERT_EQUAL(1, passed);
            ++served;
            TEST_ASSERT_EQUAL(start + served * 50u, sched.next());  // no accumulated drift
        }
        ++calls;
    }
    TEST_ASSERT_TRUE(calls > served);
}

void test_scheduler_reports_missed_deadlines() {
    PeriodicDeadline sched(50);
    sched.start(1000);
    TEST_ASSERT_EQUAL(0, sched.poll(999));
    TEST_ASSERT_EQUAL(1, sched.poll(1000));
    TEST_ASSERT_EQUAL(4, sched.poll(1200));  // 1050, 1100, 1150, 1200
    TEST_ASSERT_EQUAL(1250u, sched.next());
}

void test_backoff_doubles_to_cap() {
    Backoff b(500, 16000, 7);
    uint32_t last = 0;
    for (int i = 0; i < 10; ++i) {
        const uint32_t d = b.next_delay();
        const uint32_t nominal = (500u << i) < 16000u ? (500u << i) : 16000u;
        TEST_ASSERT_TRUE(d >= nominal && d <= nominal + nominal / 4);
        last = d;
    }
    TEST_ASSERT_TRUE(last >= 16000u);
    b.reset();
    TEST_ASSERT_TRUE(b.next_delay() <= 625u);
}

int main() {
    UNITY_BEGIN();
    RUN_TEST(test_crc_check_value);
    RUN_TEST(test_cobs_round_trip_all_lengths);
    RUN_TEST(test_cobs_encode_refuses_small_buffer);
    RUN_TEST(test_cobs_decode_rejects_overrun);
    RUN_TEST(test_round_trip_every_message);
    RUN_TEST(test_node_packet_round_trip_and_rejects);
    RUN_TEST(test_every_single_byte_corruption_rejected);
    RUN_TEST(test_every_truncation_rejected);
    RUN_TEST(test_resync_after_arbitrary_garbage);
    RUN_TEST(test_oversize_frame_is_skipped_to_next_delimiter);
    RUN_TEST(test_max_size_frames);
    RUN_TEST(test_version_mismatch_counted);
    RUN_TEST(test_ring_overflow_counted_and_fifo_kept);
    RUN_TEST(test_scheduler_is_drift_free);
    RUN_TEST(test_scheduler_reports_missed_deadlines);
    RUN_TEST(test_backoff_doubles_to_cap);
    return UNITY_END();
}
