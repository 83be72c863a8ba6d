#include "messages.h"

#include <string.h>

#include "auth.h"
#include "wire.h"

namespace rssilink {

namespace {

constexpr size_t kSampleSize = 10;

// The node's sample (id, role, seq, node ms, RSSI, flags) has the same 10-byte
// layout in the ESP-NOW packet and in the serial READING body; both structs
// carry these fields under the same names.
template <typename Sample>
void put_sample(uint8_t* b, const Sample& s) {
    b[0] = s.node_id;
    b[1] = s.role;
    put_u16(b + 2, s.seq);
    put_u32(b + 4, s.node_ms);
    b[8] = static_cast<uint8_t>(s.rssi_dbm);
    b[9] = s.flags;
}

template <typename Sample>
bool get_sample(const uint8_t* b, Sample* s) {
    if (b[1] > kRoleReference) return false;
    s->node_id = b[0];
    s->role = b[1];
    s->seq = get_u16(b + 2);
    s->node_ms = get_u32(b + 4);
    s->rssi_dbm = static_cast<int8_t>(b[8]);
    s->flags = b[9];
    return true;
}

}  // namespace

size_t encode_body(const Reading& m, uint8_t* b) {
    put_sample(b, m);
    put_u32(b + kSampleSize, m.coord_ms);
    return kReadingBodySize;
}

size_t encode_body(const Hello& m, uint8_t* b) {
    b[0] = m.fw_major;
    b[1] = m.fw_minor;
    b[2] = m.fw_patch;
    b[3] = m.protocol_version;
    b[4] = m.channel;
    b[5] = m.reason;
    memcpy(b + 6, m.mac, 6);
    put_u32(b + 12, m.coord_ms);
    put_u32(b + 16, m.baud);
    return kHelloBodySize;
}

size_t encode_body(const Status& m, uint8_t* b) {
    const uint8_t count = m.node_count <= kMaxNodes ? m.node_count : kMaxNodes;
    put_u32(b, m.coord_ms);
    b[4] = m.channel;
    put_u32(b + 5, m.ring_overflows);
    put_u32(b + 9, m.serial_overflows);
    put_u32(b + 13, m.rejected);
    b[17] = count;
    uint8_t* p = b + kStatusHeadSize;
    for (uint8_t i = 0; i < count; ++i, p += kStatusNodeSize) {
        const NodeCounters& n = m.nodes[i];
        p[0] = n.node_id;
        put_u32(p + 1, n.received);
        put_u32(p + 5, n.forwarded);
        put_u32(p + 9, n.dropped);
        put_u32(p + 13, n.duplicates);
        put_u32(p + 17, n.missed);
    }
    return kStatusHeadSize + count * kStatusNodeSize;
}

bool decode_body(const uint8_t* b, size_t len, Reading* m) {
    if (len != kReadingBodySize || !get_sample(b, m)) return false;
    m->coord_ms = get_u32(b + kSampleSize);
    return true;
}

bool decode_body(const uint8_t* b, size_t len, Hello* m) {
    if (len != kHelloBodySize) return false;
    m->fw_major = b[0];
    m->fw_minor = b[1];
    m->fw_patch = b[2];
    m->protocol_version = b[3];
    m->channel = b[4];
    m->reason = b[5];
    memcpy(m->mac, b + 6, 6);
    m->coord_ms = get_u32(b + 12);
    m->baud = get_u32(b + 16);
    return true;
}

bool decode_body(const uint8_t* b, size_t len, Status* m) {
    if (len < kStatusHeadSize) return false;
    const uint8_t count = b[17];
    if (count > kMaxNodes || len != kStatusHeadSize + count * kStatusNodeSize) return false;
    m->coord_ms = get_u32(b);
    m->channel = b[4];
    m->ring_overflows = get_u32(b + 5);
    m->serial_overflows = get_u32(b + 9);
    m->rejected = get_u32(b + 13);
    m->node_count = count;
    const uint8_t* p = b + kStatusHeadSize;
    for (uint8_t i = 0; i < count; ++i, p += kStatusNodeSize) {
        NodeCounters& n = m->nodes[i];
        n.node_id = p[0];
        n.received = get_u32(p + 1);
        n.forwarded = get_u32(p + 5);
        n.dropped = get_u32(p + 9);
        n.duplicates = get_u32(p + 13);
        n.missed = get_u32(p + 17);
    }
    return true;
}

size_t encode_body(const Health& m, uint8_t* b) {
    const uint32_t fields[11] = {m.coord_ms,         m.faults,         m.unknown_mac,
                                 m.malformed,        m.bad_tag,        m.replayed,
                                 m.stale,            m.unconfirmed_dropped, m.challenges_sent,
                                 m.confirms_accepted, m.hello_requests_deferred};
    for (size_t i = 0; i < 11; ++i) put_u32(b + 4 * i, fields[i]);
    return kHealthBodySize;
}

bool decode_body(const uint8_t* b, size_t len, Health* m) {
    if (len != kHealthBodySize) return false;
    uint32_t* fields[11] = {&m->coord_ms,  &m->faults,   &m->unknown_mac,
                            &m->malformed, &m->bad_tag,  &m->replayed,
                            &m->stale,     &m->unconfirmed_dropped, &m->challenges_sent,
                            &m->confirms_accepted, &m->hello_requests_deferred};
    for (size_t i = 0; i < 11; ++i) *fields[i] = get_u32(b + 4 * i);
    return true;
}

size_t encode_body(const Heading& m, uint8_t* b) {
    b[0] = m.node_id;
    put_u16(b + 1, m.seq);
    put_u32(b + 3, m.node_ms);
    put_u16(b + 7, m.heading_cdeg);
    b[9] = m.heading_flags;
    put_u32(b + 10, m.coord_ms);
    return kHeadingBodySize;
}

bool decode_body(const uint8_t* b, size_t len, Heading* m) {
    if (len != kHeadingBodySize || get_u16(b + 7) >= kHeadingCentiDegrees) return false;
    m->node_id = b[0];
    m->seq = get_u16(b + 1);
    m->node_ms = get_u32(b + 3);
    m->heading_cdeg = get_u16(b + 7);
    m->heading_flags = b[9];
    m->coord_ms = get_u32(b + 10);
    return true;
}

// Without a heading the packet is byte for byte link version 2's; with one it
// is version 3's, the heading after the counter and under the tag.
size_t encode_packet(const NodePacket& p, const HmacSha256Key& key, uint8_t* out) {
    out[0] = p.has_heading ? kLinkVersion : kLinkVersionBase;
    out[1] = kPacketReading;
    put_sample(out + 2, p);
    put_u32(out + 12, p.session);
    put_u32(out + 16, p.counter);
    size_t size = kReadingPacketSize;
    if (p.has_heading) {
        put_u16(out + 20, p.heading_cdeg);
        out[22] = p.heading_flags;
        out[23] = 0;
        size = kHeadingReadingPacketSize;
    }
    seal(key, out, size - kTagSize);
    return size;
}

size_t encode_packet(const Challenge& c, const HmacSha256Key& key, uint8_t* out) {
    out[0] = kLinkVersionBase;
    out[1] = kPacketChallenge;
    out[2] = c.node_id;
    out[3] = 0;
    memcpy(out + 4, c.nonce, kNonceSize);
    seal(key, out, kChallengePacketSize - kTagSize);
    return kChallengePacketSize;
}

size_t encode_packet(const Confirm& c, const HmacSha256Key& key, uint8_t* out) {
    out[0] = kLinkVersionBase;
    out[1] = kPacketConfirm;
    out[2] = c.node_id;
    out[3] = 0;
    put_u32(out + 4, c.session);
    put_u32(out + 8, c.counter);
    put_u32(out + 12, c.node_ms);
    memcpy(out + 16, c.nonce, kNonceSize);
    seal(key, out, kConfirmPacketSize - kTagSize);
    return kConfirmPacketSize;
}

bool decode_packet(const uint8_t* in, size_t len, NodePacket* p) {
    if (packet_kind(in, len) != kPacketReading) return false;
    const bool heading = in[0] == kLinkVersion;
    if (len != (heading ? kHeadingReadingPacketSize : kReadingPacketSize)) return false;
    if (heading && (get_u16(in + 20) >= kHeadingCentiDegrees || in[23] != 0)) return false;
    if (!get_sample(in + 2, p)) return false;
    p->session = get_u32(in + 12);
    p->counter = get_u32(in + 16);
    p->has_heading = heading;
    p->heading_cdeg = heading ? get_u16(in + 20) : 0;
    p->heading_flags = heading ? in[22] : 0;
    return true;
}

bool decode_packet(const uint8_t* in, size_t len, Challenge* c) {
    if (len != kChallengePacketSize || packet_kind(in, len) != kPacketChallenge || in[3] != 0)
        return false;
    c->node_id = in[2];
    memcpy(c->nonce, in + 4, kNonceSize);
    return true;
}

bool decode_packet(const uint8_t* in, size_t len, Confirm* c) {
    if (len != kConfirmPacketSize || packet_kind(in, len) != kPacketConfirm || in[3] != 0)
        return false;
    c->node_id = in[2];
    c->session = get_u32(in + 4);
    c->counter = get_u32(in + 8);
    c->node_ms = get_u32(in + 12);
    memcpy(c->nonce, in + 16, kNonceSize);
    return true;
}

}  // namespace rssilink
