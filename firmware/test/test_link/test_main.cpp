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

bool hex_equals(const uint8_t* bytes, size_t len, const char* hex) {
    if (strlen(hex) != 2 * len) return false;
    static const char* digits = "0123456789abcdef";
    for (size_t i = 0; i < len; ++i) {
        if (hex[2 * i] != digits[bytes[i] >> 4] || hex[2 * i + 1] != digits[bytes[i] & 15]) {
            return false;
        }
    }
    return true;
}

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

HmacSha256Key test_key(uint8_t id) {
    const uint8_t master[kMasterKeySize] = {0x42};
    uint8_t key[kNodeKeySize];
    derive_node_key(master, id, key);
    return HmacSha256Key(key, sizeof key);
}

void test_node_packet_round_trip_and_rejects() {
    const NodePacket p{7, kRoleTarget, 513, 0x01020304u, -90, kFlagBoot | kFlagAssociated,
                       0xA1B2C3D4u, 77};
    const HmacSha256Key key = test_key(7);
    uint8_t b[kReadingPacketSize];
    TEST_ASSERT_EQUAL(kReadingPacketSize, encode_packet(p, key, b));
    NodePacket q{};
    TEST_ASSERT_TRUE(decode_packet(b, sizeof b, &q));
    TEST_ASSERT_TRUE(verify(key, b, sizeof b));
    TEST_ASSERT_EQUAL(p.seq, q.seq);
    TEST_ASSERT_EQUAL(p.node_ms, q.node_ms);
    TEST_ASSERT_EQUAL(p.rssi_dbm, q.rssi_dbm);
    TEST_ASSERT_EQUAL(p.session, q.session);
    TEST_ASSERT_EQUAL(p.counter, q.counter);
    TEST_ASSERT_FALSE(verify(test_key(6), b, sizeof b));  // another node's key
    TEST_ASSERT_FALSE(decode_packet(b, sizeof b - 1, &q));
    b[0] = kLinkVersion + 1;
    TEST_ASSERT_FALSE(decode_packet(b, sizeof b, &q));
    b[0] = 1;  // a version-1 (unauthenticated) payload is not this link's
    TEST_ASSERT_FALSE(decode_packet(b, sizeof b, &q));
}

// FIPS 180-2 appendix B examples.
void test_sha256_fips_vectors() {
    struct V {
        const char* msg;
        const char* hex;
    } vs[] = {
        {"abc", "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"},
        {"", "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"},
        {"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq",
         "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"},
    };
    for (const V& v : vs) {
        uint8_t out[kSha256Size];
        sha256(reinterpret_cast<const uint8_t*>(v.msg), strlen(v.msg), out);
        TEST_ASSERT_TRUE(hex_equals(out, kSha256Size, v.hex));
    }
    // One million 'a', fed in uneven pieces (buffering across block edges).
    Sha256 h;
    uint8_t a[997];
    memset(a, 'a', sizeof a);
    size_t left = 1000000;
    while (left) {
        const size_t n = left < sizeof a ? left : (next_random() % sizeof a) + 1;
        h.update(a, n);
        left -= n;
    }
    uint8_t out[kSha256Size];
    h.finish(out);
    TEST_ASSERT_TRUE(hex_equals(out, kSha256Size,
                                "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0"));
}

// RFC 4231 test cases 1-7 (case 5 is truncated to 128 bits there).
void test_hmac_sha256_rfc4231() {
    uint8_t k1[20], k3[20], d3[50], k4[25], d4[50], k5[20], k6[131];
    memset(k1, 0x0b, sizeof k1);
    memset(k3, 0xaa, sizeof k3);
    memset(d3, 0xdd, sizeof d3);
    for (uint8_t i = 0; i < 25; ++i) k4[i] = static_cast<uint8_t>(i + 1);
    memset(d4, 0xcd, sizeof d4);
    memset(k5, 0x0c, sizeof k5);
    memset(k6, 0xaa, sizeof k6);
    const char* m6 = "Test Using Larger Than Block-Size Key - Hash Key First";
    const char* m7 =
        "This is a test using a larger than block-size key and a larger than block-size data. "
        "The key needs to be hashed before being used by the HMAC algorithm.";
    struct V {
        const uint8_t* key;
        size_t key_len;
        const uint8_t* msg;
        size_t msg_len;
        const char* hex;  // may be a prefix (case 5)
    } vs[] = {
        {k1, sizeof k1, reinterpret_cast<const uint8_t*>("Hi There"), 8,
         "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"},
        {reinterpret_cast<const uint8_t*>("Jefe"), 4,
         reinterpret_cast<const uint8_t*>("what do ya want for nothing?"), 28,
         "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"},
        {k3, sizeof k3, d3, sizeof d3,
         "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe"},
        {k4, sizeof k4, d4, sizeof d4,
         "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b"},
        {k5, sizeof k5, reinterpret_cast<const uint8_t*>("Test With Truncation"), 20,
         "a3b6167473100ee06e0c796c2955552b"},
        {k6, sizeof k6, reinterpret_cast<const uint8_t*>(m6), strlen(m6),
         "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54"},
        {k6, sizeof k6, reinterpret_cast<const uint8_t*>(m7), strlen(m7),
         "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2"},
    };
    for (const V& v : vs) {
        uint8_t out[kSha256Size];
        hmac_sha256(v.key, v.key_len, v.msg, v.msg_len, out);
        TEST_ASSERT_TRUE(hex_equals(out, strlen(v.hex) / 2, v.hex));
        // The prepared key gives the same tag, and is reusable.
        const HmacSha256Key prepared(v.key, v.key_len);
        for (int again = 0; again < 2; ++again) {
            prepared.mac(v.msg, v.msg_len, out);
            TEST_ASSERT_TRUE(hex_equals(out, strlen(v.hex) / 2, v.hex));
        }
    }
}

void test_derived_keys_differ_per_node_and_purpose() {
    uint8_t master[kMasterKeySize];
    for (size_t i = 0; i < sizeof master; ++i) master[i] = static_cast<uint8_t>(i);
    uint8_t a[kNodeKeySize], b[kNodeKeySize], lmk_a[kEspNowKeySize], lmk_b[kEspNowKeySize],
        pmk[kEspNowKeySize];
    derive_node_key(master, 1, a);
    derive_node_key(master, 2, b);
    TEST_ASSERT_TRUE(memcmp(a, b, sizeof a) != 0);
    derive_espnow_lmk(master, 1, lmk_a);
    derive_espnow_lmk(master, 2, lmk_b);
    derive_espnow_pmk(master, pmk);
    TEST_ASSERT_TRUE(memcmp(lmk_a, lmk_b, sizeof lmk_a) != 0);
    TEST_ASSERT_TRUE(memcmp(lmk_a, a, sizeof lmk_a) != 0);
    TEST_ASSERT_TRUE(memcmp(pmk, lmk_a, sizeof pmk) != 0);
    // The derivation is HMAC-SHA256(master, label || id): pinned here so the
    // nodes and the coordinator of two firmware versions keep agreeing.
    uint8_t msg[21], want[kSha256Size];
    memcpy(msg, "rssilink/v2/node-key", 20);
    msg[20] = 1;
    hmac_sha256(master, sizeof master, msg, sizeof msg, want);
    TEST_ASSERT_EQUAL_MEMORY(want, a, kNodeKeySize);
}

// Every byte of every authenticated packet, every wrong value: refused, by the
// layout check or the tag.
void test_every_packet_corruption_refused() {
    const HmacSha256Key key = test_key(3);
    uint8_t packets[3][kMaxPacketSize];
    size_t lens[3];
    lens[0] = encode_packet(NodePacket{3, kRoleReference, 9, 1000, -50, kFlagAssociated, 5, 6},
                            key, packets[0]);
    lens[1] = encode_packet(Challenge{3, {1, 2, 3, 4, 5, 6, 7, 8}}, key, packets[1]);
    lens[2] = encode_packet(Confirm{3, 5, 7, 1234, {8, 7, 6, 5, 4, 3, 2, 1}}, key, packets[2]);
    for (int k = 0; k < 3; ++k) {
        TEST_ASSERT_TRUE(verify(key, packets[k], lens[k]));
        for (size_t pos = 0; pos < lens[k]; ++pos) {
            for (int delta = 1; delta < 256; ++delta) {
                uint8_t bad[kMaxPacketSize];
                memcpy(bad, packets[k], lens[k]);
                bad[pos] = static_cast<uint8_t>(bad[pos] ^ delta);
                NodePacket p;
                Challenge c;
                Confirm f;
                const bool layout = k == 0   ? decode_packet(bad, lens[k], &p)
                                    : k == 1 ? decode_packet(bad, lens[k], &c)
                                             : decode_packet(bad, lens[k], &f);
                TEST_ASSERT_FALSE(layout && verify(key, bad, lens[k]));
            }
        }
    }
    // A tag made for one kind never verifies as another kind of the same size.
    uint8_t as_reading[kMaxPacketSize];
    memcpy(as_reading, packets[2], lens[2]);
    as_reading[1] = kPacketReading;
    TEST_ASSERT_FALSE(verify(key, as_reading, lens[2]));
}

void test_health_round_trip() {
    Health h{1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 0xFFFFFFFFu};
    uint8_t frame[kMaxWireFrame];
    const size_t n = encode_frame(h, frame, sizeof frame);
    FrameDecoder d;
    TEST_ASSERT_EQUAL(1, feed_all(d, frame, n));
    TEST_ASSERT_EQUAL(kMsgHealth, d.type());
    Health g{};
    TEST_ASSERT_TRUE(d.take(&g));
    TEST_ASSERT_EQUAL_MEMORY(&h, &g, sizeof h);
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
    RUN_TEST(test_sha256_fips_vectors);
    RUN_TEST(test_hmac_sha256_rfc4231);
    RUN_TEST(test_derived_keys_differ_per_node_and_purpose);
    RUN_TEST(test_every_packet_corruption_refused);
    RUN_TEST(test_health_round_trip);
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
