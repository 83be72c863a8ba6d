// Golden vectors: frames written by the C++ encoder, with the fields they hold,
// for both decoders to agree on (tests/test_vectors.py, docs/protocol.md).
// Writes DIR/frames.json, DIR/stream.bin and DIR/stream.json (protocol 1, as
// every host decoder knows it), DIR/health.json (the HEALTH frame, 0x04, that
// firmware 2 adds) and DIR/radio_packets.json (ESP-NOW payloads of link
// version 2 under a fixed test master key, for any other implementation).
#include <stdio.h>
#include <string.h>

#include <string>
#include <vector>

#include "rssilink.h"

using namespace rssilink;

namespace {

struct Vector {
    std::string name, type, fields_json;
    std::vector<uint8_t> wire;
};

std::string hex(const std::vector<uint8_t>& bytes) {
    static const char* digits = "0123456789abcdef";
    std::string s;
    for (uint8_t b : bytes) {
        s += digits[b >> 4];
        s += digits[b & 15];
    }
    return s;
}

std::vector<uint8_t> wire_of(const uint8_t* frame, size_t n) {
    if (n == 0) {
        fprintf(stderr, "make_vectors: a vector did not fit a frame\n");
        exit(1);
    }
    return std::vector<uint8_t>(frame, frame + n);
}

const char* role_name(uint8_t role) { return role == kRoleReference ? "reference" : "target"; }

Vector reading(const char* name, const Reading& r) {
    uint8_t frame[kMaxWireFrame];
    char f[256];
    snprintf(f, sizeof f,
             "{\"node_id\": %u, \"role\": \"%s\", \"seq\": %u, \"node_ms\": %u, \"rssi_dbm\": %d, "
             "\"flags\": %u, \"coord_ms\": %u}",
             r.node_id, role_name(r.role), r.seq, r.node_ms, r.rssi_dbm, r.flags, r.coord_ms);
    return {name, "reading", f, wire_of(frame, encode_frame(r, frame, sizeof frame))};
}

Vector hello(const char* name, const Hello& h) {
    uint8_t frame[kMaxWireFrame];
    char f[320];
    snprintf(f, sizeof f,
             "{\"fw_major\": %u, \"fw_minor\": %u, \"fw_patch\": %u, \"protocol_version\": %u, "
             "\"channel\": %u, \"mac\": \"%02x:%02x:%02x:%02x:%02x:%02x\", \"coord_ms\": %u, "
             "\"baud\": %u, \"reason\": %u}",
             h.fw_major, h.fw_minor, h.fw_patch, h.protocol_version, h.channel, h.mac[0],
             h.mac[1], h.mac[2], h.mac[3], h.mac[4], h.mac[5], h.coord_ms, h.baud, h.reason);
    return {name, "hello", f, wire_of(frame, encode_frame(h, frame, sizeof frame))};
}

Vector status(const char* name, const Status& s) {
    uint8_t frame[kMaxWireFrame];
    char head[200];
    snprintf(head, sizeof head,
             "{\"coord_ms\": %u, \"channel\": %u, \"ring_overflows\": %u, "
             "\"serial_overflows\": %u, \"rejected\": %u, \"nodes\": [",
             s.coord_ms, s.channel, s.ring_overflows, s.serial_overflows, s.rejected);
    std::string f = head;
    for (uint8_t i = 0; i < s.node_count; ++i) {
        const NodeCounters& n = s.nodes[i];
        char entry[200];
        snprintf(entry, sizeof entry,
                 "%s{\"node_id\": %u, \"received\": %u, \"forwarded\": %u, \"dropped\": %u, "
                 "\"duplicates\": %u, \"missed\": %u}",
                 i ? ", " : "", n.node_id, n.received, n.forwarded, n.dropped, n.duplicates,
                 n.missed);
        f += entry;
    }
    f += "]}";
    return {name, "status", f, wire_of(frame, encode_frame(s, frame, sizeof frame))};
}

Vector hello_request() {
    uint8_t frame[kMaxWireFrame], body = 0;
    return {"hello_request", "hello_request", "{}",
            wire_of(frame, encode_frame(kMsgHelloRequest, &body, 0, frame, sizeof frame))};
}

Status status_with(uint8_t count, uint32_t base) {
    Status s{};
    s.coord_ms = base * 1000u + 17u;
    s.channel = 6;
    s.ring_overflows = base;
    s.serial_overflows = base * 3u;
    s.rejected = base * 7u;
    s.node_count = count;
    for (uint8_t i = 0; i < count; ++i) {
        s.nodes[i] = NodeCounters{i, base * 20u + i, base * 20u + i - 1u, i, base, 2u * i};
    }
    return s;
}

std::vector<Vector> all_vectors() {
    std::vector<Vector> v;
    v.push_back(reading("reading_typical", Reading{0, kRoleTarget, 1234, 61750, -57,
                                                    kFlagAssociated | kFlagChanged, 60012}));
    v.push_back(reading("reading_reference", Reading{4, kRoleReference, 7, 350, -48,
                                                      kFlagAssociated, 401}));
    v.push_back(reading("reading_zero_fields", Reading{0, kRoleTarget, 0, 0, 0, 0, 0}));
    v.push_back(reading("reading_max_fields", Reading{255, kRoleReference, 65535, 0xFFFFFFFFu,
                                                       127, 0xFF, 0xFFFFFFFFu}));
    v.push_back(reading("reading_rssi_min", Reading{2, kRoleReference, 65535, 100, -128,
                                                     kFlagAssociated | kFlagLate, 0x00010000u}));
    v.push_back(reading("reading_rssi_failed", Reading{3, kRoleReference, 40, 2000,
                                                        kRssiFailure, kFlagRssiFailed, 2001}));
    v.push_back(reading("reading_boot_extra_target", Reading{5, kRoleTarget, 0, 301, -70,
                                                              kFlagAssociated | kFlagBoot, 5000}));
    v.push_back(hello("hello_boot", Hello{1, 0, 0, kProtocolVersion, 6, kHelloBoot,
                                          {0x02, 0x52, 0x53, 0x53, 0x49, 0xFE}, 0, 115200}));
    v.push_back(hello("hello_request_reply", Hello{1, 2, 3, kProtocolVersion, 11, kHelloRequest,
                                                   {0xA4, 0xCF, 0x12, 0x00, 0x00, 0x01},
                                                   0xDEADBEEFu, 921600}));
    v.push_back(hello("hello_channel_change", Hello{255, 255, 255, kProtocolVersion, 13,
                                                    kHelloChannelChange,
                                                    {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF},
                                                    0xFFFFFFFFu, 0xFFFFFFFFu}));
    v.push_back(status("status_no_nodes", status_with(0, 0)));
    v.push_back(status("status_five_nodes", status_with(5, 100)));
    Status full = status_with(kMaxNodes, 0x7FFFFFFFu);
    full.nodes[9] = NodeCounters{31, 0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu,
                                 0xFFFFFFFFu};
    v.push_back(status("status_max_size", full));
    v.push_back(hello_request());
    return v;
}

bool write_text(const std::string& path, const std::string& text) {
    FILE* f = fopen(path.c_str(), "wb");
    if (!f) return false;
    fwrite(text.data(), 1, text.size(), f);
    return fclose(f) == 0;
}

// A stream of all vectors with garbage, damaged and truncated copies between
// them; stream.json holds what the C++ decoder made of it.
bool write_stream(const std::string& dir, const std::vector<Vector>& vectors) {
    std::vector<uint8_t> stream;
    uint32_t rng = 2463534242u;
    auto next = [&rng]() {
        rng ^= rng << 13;
        rng ^= rng >> 17;
        rng ^= rng << 5;
        return rng;
    };
    for (int round = 0; round < 3; ++round) {
        for (const Vector& v : vectors) {
            switch (next() % 4) {
                case 0: {  // garbage, ending at a delimiter
                    const uint32_t n = next() % 40;
                    for (uint32_t i = 0; i < n; ++i) stream.push_back(static_cast<uint8_t>(next()));
                    stream.push_back(0);
                    break;
                }
                case 1: {  // a damaged copy (one byte, never into 0x00)
                    std::vector<uint8_t> bad = v.wire;
                    const size_t pos = next() % (bad.size() - 1);
                    uint8_t b;
                    do b = static_cast<uint8_t>(bad[pos] ^ (1 + next() % 255));
                    while (b == 0);
                    bad[pos] = b;
                    stream.insert(stream.end(), bad.begin(), bad.end());
                    break;
                }
                case 2:  // a truncated copy
                    stream.insert(stream.end(), v.wire.begin(),
                                  v.wire.begin() + 1 + next() % (v.wire.size() - 2));
                    stream.push_back(0);
                    break;
                default:
                    break;
            }
            stream.insert(stream.end(), v.wire.begin(), v.wire.end());
        }
    }
    // Frames with a good CRC that a decoder must still refuse, each its own way.
    uint8_t body[kMaxBodySize] = {1, 2, 3}, frame[kMaxWireFrame];
    const size_t wrong_version = encode_frame(kMsgReading, body, kReadingBodySize, frame,
                                              sizeof frame, kProtocolVersion + 1);
    stream.insert(stream.end(), frame, frame + wrong_version);
    const size_t unknown = encode_frame(0x7E, body, 3, frame, sizeof frame);
    stream.insert(stream.end(), frame, frame + unknown);
    const size_t short_body = encode_frame(kMsgReading, body, 3, frame, sizeof frame);
    stream.insert(stream.end(), frame, frame + short_body);
    stream.insert(stream.end(), vectors[0].wire.begin(), vectors[0].wire.end());

    FrameDecoder d;
    std::string accepted;
    for (uint8_t b : stream) {
        if (d.feed(b)) {
            // Check the body as a consumer would, so bad layouts count as malformed.
            Reading r;
            Hello h;
            Status st;
            const bool ok = d.type() == kMsgReading   ? d.take(&r)
                            : d.type() == kMsgHello   ? d.take(&h)
                            : d.type() == kMsgStatus  ? d.take(&st)
                                                      : d.body_len() == 0;
            if (!ok) continue;
            if (!accepted.empty()) accepted += ", ";
            accepted += std::to_string(d.type());
        }
    }
    const DecoderCounters& c = d.counters();
    char json[512];
    snprintf(json, sizeof json,
             "{\n  \"bytes\": %zu,\n  \"frames_ok\": %u,\n  \"crc_failures\": %u,\n"
             "  \"malformed\": %u,\n  \"unknown_type\": %u,\n  \"version_mismatch\": %u,\n"
             "  \"bytes_skipped\": %u,\n  \"accepted_types\": [",
             stream.size(), c.frames_ok, c.crc_failures, c.malformed, c.unknown_type,
             c.version_mismatch, c.bytes_skipped);
    FILE* f = fopen((dir + "/stream.bin").c_str(), "wb");
    if (!f) return false;
    fwrite(stream.data(), 1, stream.size(), f);
    fclose(f);
    return write_text(dir + "/stream.json", std::string(json) + accepted + "]\n}\n");
}

std::string health_json(const char* name, const Health& h) {
    uint8_t frame[kMaxWireFrame];
    char f[400];
    snprintf(f, sizeof f,
             "{\"coord_ms\": %u, \"faults\": %u, \"unknown_mac\": %u, \"malformed\": %u, "
             "\"bad_tag\": %u, \"replayed\": %u, \"stale\": %u, \"unconfirmed_dropped\": %u, "
             "\"challenges_sent\": %u, \"confirms_accepted\": %u, "
             "\"hello_requests_deferred\": %u}",
             h.coord_ms, h.faults, h.unknown_mac, h.malformed, h.bad_tag, h.replayed, h.stale,
             h.unconfirmed_dropped, h.challenges_sent, h.confirms_accepted,
             h.hello_requests_deferred);
    return std::string("    {\"name\": \"") + name + "\", \"type\": \"health\", \"fields\": " + f +
           ", \"wire_hex\": \"" + hex(wire_of(frame, encode_frame(h, frame, sizeof frame))) + "\"}";
}

bool write_health(const std::string& dir) {
    std::string json = "{\n  \"protocol_version\": " + std::to_string(kProtocolVersion) +
                       ",\n  \"type_code\": " + std::to_string(kMsgHealth) + ",\n  \"vectors\": [\n";
    json += health_json("health_zero", Health{}) + ",\n";
    json += health_json("health_attack", Health{61000, 0, 120, 35, 4100, 3900, 2, 1, 31, 30, 0}) + ",\n";
    json += health_json("health_faults", Health{1000, kFaultMacAddress | kFaultEspNowPeer, 0, 0, 0,
                                                0, 0, 0, 0, 0, 12}) + ",\n";
    json += health_json("health_max", Health{0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu,
                                             0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu,
                                             0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu}) + "\n";
    json += "  ]\n}\n";
    return write_text(dir + "/health.json", json);
}

std::string heading_json(const char* name, const Heading& h) {
    uint8_t frame[kMaxWireFrame];
    char f[300];
    snprintf(f, sizeof f,
             "{\"node_id\": %u, \"seq\": %u, \"node_ms\": %u, \"heading_cdeg\": %u, "
             "\"flags\": %u, \"coord_ms\": %u}",
             h.node_id, h.seq, h.node_ms, h.heading_cdeg, h.heading_flags, h.coord_ms);
    return std::string("    {\"name\": \"") + name + "\", \"type\": \"heading\", \"fields\": " + f +
           ", \"wire_hex\": \"" + hex(wire_of(frame, encode_frame(h, frame, sizeof frame))) + "\"}";
}

// HEADING (firmware 2.1) has vectors of its own, as HEALTH does: frames.json and
// stream.bin stay what a decoder of firmware 2.0 was checked against.
bool write_heading(const std::string& dir) {
    std::string json = "{\n  \"protocol_version\": " + std::to_string(kProtocolVersion) +
                       ",\n  \"type_code\": " + std::to_string(kMsgHeading) + ",\n  \"vectors\": [\n";
    json += heading_json("heading_uncalibrated", Heading{0, 0, 300, 0, 0, 320}) + ",\n";
    json += heading_json("heading_calibrated", Heading{0, 4121, 206350, 9000,
                                                       kHeadingCalibrated | kHeadingAtRest,
                                                       202011}) + ",\n";
    json += heading_json("heading_fault", Heading{5, 65535, 0xFFFFFFFFu, 35999,
                                                  kHeadingCalibrated | kHeadingFault |
                                                      kHeadingSaturated,
                                                  0xFFFFFFFFu}) + "\n";
    json += "  ]\n}\n";
    return write_text(dir + "/heading.json", json);
}

bool write_radio_packets(const std::string& dir) {
    uint8_t master[kMasterKeySize];
    for (size_t i = 0; i < sizeof master; ++i) master[i] = static_cast<uint8_t>(i);
    std::string json = "{\n  \"link_versions\": [" + std::to_string(kLinkVersionBase) + ", " +
                       std::to_string(kLinkVersion) + "]" +
                       ",\n  \"master_key_hex\": \"" +
                       hex(std::vector<uint8_t>(master, master + sizeof master)) +
                       "\",\n  \"node_keys_hex\": {";
    for (uint8_t id = 0; id < 5; ++id) {
        uint8_t k[kNodeKeySize];
        derive_node_key(master, id, k);
        json += std::string(id ? ", " : "") + "\"" + std::to_string(id) + "\": \"" +
                hex(std::vector<uint8_t>(k, k + sizeof k)) + "\"";
    }
    json += "},\n  \"packets\": [\n";
    uint8_t k[kNodeKeySize], p[kMaxPacketSize];
    derive_node_key(master, 3, k);
    const HmacSha256Key key(k, sizeof k);
    char line[300];
    const NodePacket r{3, kRoleReference, 412, 24650, -52, kFlagAssociated, 0x1A2B3C4Du, 411};
    snprintf(line, sizeof line,
             "    {\"kind\": \"reading\", \"node_id\": 3, \"seq\": 412, \"node_ms\": 24650, "
             "\"rssi_dbm\": -52, \"flags\": 1, \"session\": %u, \"counter\": 411, ",
             r.session);
    json += std::string(line) + "\"hex\": \"" + hex(wire_of(p, encode_packet(r, key, p))) + "\"},\n";
    // Link version 3: the same reading from a gyro node (a target: id 0's key).
    uint8_t k0[kNodeKeySize];
    derive_node_key(master, 0, k0);
    const HmacSha256Key key0(k0, sizeof k0);
    NodePacket g{0, kRoleTarget, 412, 24650, -52, kFlagAssociated, 0x1A2B3C4Du, 411};
    g.has_heading = true;
    g.heading_cdeg = 27015;
    g.heading_flags = kHeadingCalibrated;
    snprintf(line, sizeof line,
             "    {\"kind\": \"reading_heading\", \"node_id\": 0, \"seq\": 412, \"node_ms\": 24650, "
             "\"rssi_dbm\": -52, \"flags\": 1, \"session\": %u, \"counter\": 411, "
             "\"heading_cdeg\": 27015, \"heading_flags\": 1, ",
             g.session);
    json += std::string(line) + "\"hex\": \"" + hex(wire_of(p, encode_packet(g, key0, p))) + "\"},\n";
    const Challenge c{3, {0x10, 0x32, 0x54, 0x76, 0x98, 0xBA, 0xDC, 0xFE}};
    json += "    {\"kind\": \"challenge\", \"node_id\": 3, \"nonce_hex\": \"1032547698badcfe\", "
            "\"hex\": \"" + hex(wire_of(p, encode_packet(c, key, p))) + "\"},\n";
    Confirm a{3, 0x1A2B3C4Du, 412, 24700, {}};
    memcpy(a.nonce, c.nonce, kNonceSize);
    snprintf(line, sizeof line,
             "    {\"kind\": \"confirm\", \"node_id\": 3, \"session\": %u, \"counter\": 412, "
             "\"node_ms\": 24700, \"nonce_hex\": \"1032547698badcfe\", ",
             a.session);
    json += std::string(line) + "\"hex\": \"" + hex(wire_of(p, encode_packet(a, key, p))) + "\"}\n";
    json += "  ]\n}\n";
    return write_text(dir + "/radio_packets.json", json);
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: make_vectors DIR\n");
        return 2;
    }
    const std::string dir = argv[1];
    const std::vector<Vector> vectors = all_vectors();
    std::string json = "{\n  \"protocol_version\": " + std::to_string(kProtocolVersion) +
                       ",\n  \"vectors\": [\n";
    for (size_t i = 0; i < vectors.size(); ++i) {
        const Vector& v = vectors[i];
        // Every vector must come back out of the C++ decoder before it is written.
        FrameDecoder d;
        int got = 0;
        for (uint8_t b : v.wire) got += d.feed(b) ? 1 : 0;
        if (got != 1) {
            fprintf(stderr, "make_vectors: %s does not decode\n", v.name.c_str());
            return 1;
        }
        json += "    {\"name\": \"" + v.name + "\", \"type\": \"" + v.type +
                "\", \"fields\": " + v.fields_json + ", \"wire_hex\": \"" + hex(v.wire) + "\"}" +
                (i + 1 < vectors.size() ? ",\n" : "\n");
    }
    json += "  ]\n}\n";
    if (!write_text(dir + "/frames.json", json) || !write_stream(dir, vectors) ||
        !write_health(dir) || !write_heading(dir) || !write_radio_packets(dir)) {
        fprintf(stderr, "make_vectors: cannot write to %s\n", dir.c_str());
        return 1;
    }
    printf("wrote %zu vectors and a test stream to %s\n", vectors.size(), dir.c_str());
    return 0;
}
