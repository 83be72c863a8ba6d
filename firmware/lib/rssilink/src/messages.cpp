#include "messages.h"

#include <string.h>

#include "wire.h"

namespace rssilink {

size_t encode_body(const Reading& m, uint8_t* b) {
    b[0] = m.node_id;
    b[1] = m.role;
    put_u16(b + 2, m.seq);
    put_u32(b + 4, m.node_ms);
    b[8] = static_cast<uint8_t>(m.rssi_dbm);
    b[9] = m.flags;
    put_u32(b + 10, m.coord_ms);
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
    if (len != kReadingBodySize || b[1] > kRoleReference) return false;
    m->node_id = b[0];
    m->role = b[1];
    m->seq = get_u16(b + 2);
    m->node_ms = get_u32(b + 4);
    m->rssi_dbm = static_cast<int8_t>(b[8]);
    m->flags = b[9];
    m->coord_ms = get_u32(b + 10);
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

void encode_packet(const NodePacket& p, uint8_t* out) {
    out[0] = kLinkVersion;
    out[1] = kPacketReading;
    out[2] = p.node_id;
    out[3] = p.role;
    put_u16(out + 4, p.seq);
    put_u32(out + 6, p.node_ms);
    out[10] = static_cast<uint8_t>(p.rssi_dbm);
    out[11] = p.flags;
}

bool decode_packet(const uint8_t* in, size_t len, NodePacket* p) {
    if (len != kNodePacketSize || in[0] != kLinkVersion || in[1] != kPacketReading) return false;
    if (in[3] > kRoleReference) return false;
    p->node_id = in[2];
    p->role = in[3];
    p->seq = get_u16(in + 4);
    p->node_ms = get_u32(in + 6);
    p->rssi_dbm = static_cast<int8_t>(in[10]);
    p->flags = in[11];
    return true;
}

}  // namespace rssilink
