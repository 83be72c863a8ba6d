// Mutation fuzz of the C++ decoders (a benchmark-style command, not a unit
// test): `make -C firmware fuzz` runs 10^6 mutated serial frames through
// FrameDecoder + decode_body, and 10^6 mutated radio packets through
// decode_packet + verify, built with AddressSanitizer and UBSan.
//
// It reports, per mutation kind, how many corrupt inputs were accepted as a
// frame/packet different from the original ("undetected"). For the serial
// link, CRC-16 lets about 2^-16 of the damage that is not a short burst
// through by design (a USB cable is no adversary); for the radio link a 64-bit
// tag must let nothing through. Also checked: after any damage the decoder
// takes the next clean frame (resynchronisation).
//
//   fuzz_decoder [mutations per link, default 1000000] [seed, default 1]
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <vector>

#include "rssilink.h"

using namespace rssilink;

namespace {

struct Rng {
    uint64_t s;
    uint64_t next() {
        uint64_t z = (s += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    uint32_t below(uint32_t n) { return static_cast<uint32_t>(next() % n); }
};

enum Kind { kBit, kBits, kByte, kBytes, kBurst, kDelete, kInsert, kTruncate, kSwap, kKinds };
const char* kKindNames[kKinds] = {"1 bit",    "2-8 bits", "1 byte",   "2-4 bytes", "burst<=8",
                                  "delete 1", "insert 1", "truncate", "swap 2"};

// One mutation of `in` (never the identity), into `out`.
void mutate(Rng& rng, const std::vector<uint8_t>& in, Kind kind, std::vector<uint8_t>* out,
            bool keep_last) {
    // keep_last: the serial delimiter stays, so the damage stays inside the frame.
    const size_t n = in.size() - (keep_last ? 1 : 0);
    do {
        *out = in;
        std::vector<uint8_t>& o = *out;
        switch (kind) {
            case kBit: o[rng.below(n)] ^= static_cast<uint8_t>(1u << rng.below(8)); break;
            case kBits: {
                const uint32_t k = 2 + rng.below(7);
                for (uint32_t i = 0; i < k; ++i) o[rng.below(n)] ^= static_cast<uint8_t>(1u << rng.below(8));
                break;
            }
            case kByte: o[rng.below(n)] = static_cast<uint8_t>(rng.next()); break;
            case kBytes: {
                const uint32_t k = 2 + rng.below(3);
                for (uint32_t i = 0; i < k; ++i) o[rng.below(n)] = static_cast<uint8_t>(rng.next());
                break;
            }
            case kBurst: {
                const uint32_t len = 1 + rng.below(8), at = rng.below(static_cast<uint32_t>(n));
                for (uint32_t i = at; i < at + len && i < n; ++i) o[i] = static_cast<uint8_t>(rng.next());
                break;
            }
            case kDelete: o.erase(o.begin() + rng.below(n)); break;
            case kInsert: o.insert(o.begin() + rng.below(n + 1), static_cast<uint8_t>(rng.next())); break;
            case kTruncate: o.erase(o.begin() + rng.below(n), o.begin() + n); break;
            case kSwap: {
                const uint32_t a = rng.below(n), b = rng.below(n);
                const uint8_t t = o[a];
                o[a] = o[b];
                o[b] = t;
                break;
            }
            default: break;
        }
    } while (*out == in);
}

struct Tally {
    uint64_t tried[kKinds] = {};
    uint64_t undetected[kKinds] = {};
    uint64_t caught_by_body[kKinds] = {};  // passed the CRC, refused by decode_body
};

bool body_ok(const FrameDecoder& d) {
    Reading r;
    Hello h;
    Status s;
    Health x;
    Heading g;
    switch (d.type()) {
        case kMsgReading: return decode_body(d.body(), d.body_len(), &r);
        case kMsgHello: return decode_body(d.body(), d.body_len(), &h);
        case kMsgStatus: return decode_body(d.body(), d.body_len(), &s);
        case kMsgHealth: return decode_body(d.body(), d.body_len(), &x);
        case kMsgHeading: return decode_body(d.body(), d.body_len(), &g);
        default: return d.body_len() == 0;
    }
}

std::vector<uint8_t> wire(const uint8_t* frame, size_t n) { return std::vector<uint8_t>(frame, frame + n); }

void print_tally(const char* title, const Tally& t) {
    printf("%s\n  %-10s %9s %11s %13s\n", title, "mutation", "tried", "undetected", "body-checked");
    uint64_t tried = 0, undetected = 0, body = 0;
    for (int k = 0; k < kKinds; ++k) {
        printf("  %-10s %9llu %11llu %13llu\n", kKindNames[k], (unsigned long long)t.tried[k],
               (unsigned long long)t.undetected[k], (unsigned long long)t.caught_by_body[k]);
        tried += t.tried[k];
        undetected += t.undetected[k];
        body += t.caught_by_body[k];
    }
    printf("  %-10s %9llu %11llu %13llu\n", "total", (unsigned long long)tried,
           (unsigned long long)undetected, (unsigned long long)body);
}

double seconds() {
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

}  // namespace

int main(int argc, char** argv) {
    const uint64_t count = argc > 1 ? strtoull(argv[1], nullptr, 10) : 1000000ull;
    Rng rng{argc > 2 ? strtoull(argv[2], nullptr, 10) : 1ull};

    // ---- serial frames: every message type, STATUS at several sizes
    std::vector<std::vector<uint8_t>> frames;
    uint8_t f[kMaxWireFrame];
    frames.push_back(wire(f, encode_frame(Reading{3, kRoleReference, 4321, 123456, -57, 0x03, 99}, f, sizeof f)));
    frames.push_back(wire(f, encode_frame(Reading{0, kRoleTarget, 0, 0, 0, 0, 0}, f, sizeof f)));
    frames.push_back(wire(f, encode_frame(Hello{2, 0, 0, kProtocolVersion, 6, kHelloBoot,
                                                {0x02, 0x52, 0x53, 0x53, 0x49, 0xFE}, 20, 115200},
                                          f, sizeof f)));
    for (uint8_t nodes : {0, 5, 10}) {
        Status s{};
        s.coord_ms = 5000;
        s.channel = 6;
        s.node_count = nodes;
        for (uint8_t i = 0; i < nodes; ++i) s.nodes[i] = NodeCounters{i, 100u * i, 99u * i, i, 1, 2};
        frames.push_back(wire(f, encode_frame(s, f, sizeof f)));
    }
    frames.push_back(wire(f, encode_frame(Health{7000, 0, 1, 2, 3, 4, 0, 0, 5, 5, 0}, f, sizeof f)));
    frames.push_back(wire(f, encode_frame(Heading{0, 4121, 206350, 9000, 0x03, 202011}, f, sizeof f)));
    uint8_t empty = 0;
    frames.push_back(wire(f, encode_frame(kMsgHelloRequest, &empty, 0, f, sizeof f)));
    const std::vector<uint8_t> sentinel = frames[0];

    Tally serial;
    uint64_t resync_failures = 0, bytes = 0;
    std::vector<uint8_t> bad;
    double t0 = seconds();
    for (uint64_t i = 0; i < count; ++i) {
        const std::vector<uint8_t>& good = frames[i % frames.size()];
        const Kind kind = static_cast<Kind>(rng.below(kKinds));
        mutate(rng, good, kind, &bad, true);
        ++serial.tried[kind];
        FrameDecoder d;
        for (uint8_t b : bad) {
            if (!d.feed(b)) continue;
            // The original, decoded, for comparison.
            FrameDecoder ref;
            for (uint8_t g : good) ref.feed(g);
            const bool identical = d.type() == ref.type() && d.body_len() == ref.body_len() &&
                                   memcmp(d.body(), ref.body(), d.body_len()) == 0;
            if (identical) continue;  // damage that decodes to the original is no corruption
            if (body_ok(d)) {
                ++serial.undetected[kind];
            } else {
                ++serial.caught_by_body[kind];
            }
        }
        d.feed(kDelimiter);
        int taken = 0;
        for (uint8_t b : sentinel) taken += d.feed(b) ? 1 : 0;
        if (taken != 1) ++resync_failures;
        bytes += bad.size() + 1 + sentinel.size();
    }
    const double serial_s = seconds() - t0;
    print_tally("serial frames (COBS + CRC-16/CCITT-FALSE), mutated inside one frame:", serial);
    printf("  resynchronisation failures (next clean frame lost): %llu\n",
           (unsigned long long)resync_failures);
    printf("  %.1f s, %.0f frames/s (mutated and clean), %.1f MB fed\n\n", serial_s,
           2.0 * count / serial_s, bytes / 1e6);

    // ---- radio packets: reading (v2 and v3), challenge, confirm under one node key
    uint8_t master[kMasterKeySize] = {0x5A}, key_bytes[kNodeKeySize];
    derive_node_key(master, 4, key_bytes);
    const HmacSha256Key key(key_bytes, sizeof key_bytes);
    std::vector<std::vector<uint8_t>> packets;
    uint8_t p[kMaxPacketSize];
    packets.push_back(wire(p, encode_packet(NodePacket{4, kRoleReference, 77, 3850, -61, 0x01, 0xABCDEF01u, 77}, key, p)));
    NodePacket with_heading{4, kRoleReference, 78, 3900, -60, 0x01, 0xABCDEF01u, 78};
    with_heading.has_heading = true;  // link version 3 (a gyro node's layout)
    with_heading.heading_cdeg = 27015;
    with_heading.heading_flags = 0x03;
    packets.push_back(wire(p, encode_packet(with_heading, key, p)));
    packets.push_back(wire(p, encode_packet(Challenge{4, {1, 2, 3, 4, 5, 6, 7, 8}}, key, p)));
    packets.push_back(wire(p, encode_packet(Confirm{4, 0xABCDEF01u, 78, 3900, {1, 2, 3, 4, 5, 6, 7, 8}}, key, p)));
    Tally radio;
    t0 = seconds();
    for (uint64_t i = 0; i < count; ++i) {
        const std::vector<uint8_t>& good = packets[i % packets.size()];
        const Kind kind = static_cast<Kind>(rng.below(kKinds));
        mutate(rng, good, kind, &bad, false);
        ++radio.tried[kind];
        NodePacket r;
        Challenge c;
        Confirm a;
        const bool layout = decode_packet(bad.data(), bad.size(), &r) ||
                            decode_packet(bad.data(), bad.size(), &c) ||
                            decode_packet(bad.data(), bad.size(), &a);
        if (!layout) continue;
        if (verify(key, bad.data(), bad.size())) {
            ++radio.undetected[kind];
        } else {
            ++radio.caught_by_body[kind];  // right layout, tag refused
        }
    }
    const double radio_s = seconds() - t0;
    print_tally("radio packets (HMAC-SHA256/64 tag); body-checked = right layout, tag refused:", radio);
    printf("  %.1f s, %.0f packets/s\n", radio_s, count / radio_s);
    const uint64_t radio_undetected = [&] {
        uint64_t n = 0;
        for (uint64_t u : radio.undetected) n += u;
        return n;
    }();
    return (resync_failures == 0 && radio_undetected == 0) ? 0 : 1;
}
