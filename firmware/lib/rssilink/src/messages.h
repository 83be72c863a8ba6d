// The messages of both links and their body layouts (docs/protocol.md).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rssilink {

constexpr uint8_t kProtocolVersion = 1;  // serial frames, coordinator <-> CCU
constexpr uint8_t kLinkVersion = 1;      // ESP-NOW payload, node -> coordinator

enum MsgType : uint8_t {
    kMsgReading = 0x01,
    kMsgHello = 0x02,
    kMsgStatus = 0x03,
    kMsgHelloRequest = 0x10,
};

// READING flag bits, set by the node.
enum ReadingFlag : uint8_t {
    kFlagAssociated = 0x01,  // station associated with the WAP when sampled
    kFlagChanged = 0x02,     // RSSI differs from this node's previous sample
    kFlagRssiFailed = 0x04,  // WiFi.RSSI() returned 31 (failure) or no association
    kFlagBoot = 0x08,        // first sample since boot: seq restarted
    kFlagLate = 0x10,        // deadlines were missed before this sample
};

enum Role : uint8_t { kRoleTarget = 0, kRoleReference = 1 };

enum HelloReason : uint8_t {
    kHelloBoot = 0,
    kHelloRequest = 1,
    kHelloChannelChange = 2,
};

// The value WiFi.RSSI() returns on ESP8266 when it cannot read one.
constexpr int8_t kRssiFailure = 31;

// ESP-NOW allows 10 encrypted peers in station mode; STATUS is sized for that.
constexpr size_t kMaxNodes = 10;
constexpr uint8_t kMaxNodeId = 31;  // ids fit the coordinator's 32-bit id mask

struct Reading {
    uint8_t node_id;
    uint8_t role;
    uint16_t seq;
    uint32_t node_ms;
    int8_t rssi_dbm;
    uint8_t flags;
    uint32_t coord_ms;
};

struct Hello {
    uint8_t fw_major, fw_minor, fw_patch;
    uint8_t protocol_version;
    uint8_t channel;
    uint8_t reason;
    uint8_t mac[6];
    uint32_t coord_ms;
    uint32_t baud;
};

struct NodeCounters {
    uint8_t node_id;
    uint32_t received, forwarded, dropped, duplicates, missed;
};

struct Status {
    uint32_t coord_ms;
    uint8_t channel;
    uint32_t ring_overflows, serial_overflows, rejected;
    uint8_t node_count;
    NodeCounters nodes[kMaxNodes];
};

constexpr size_t kReadingBodySize = 14;
constexpr size_t kHelloBodySize = 20;
constexpr size_t kStatusHeadSize = 18;
constexpr size_t kStatusNodeSize = 21;
constexpr size_t kMaxBodySize = 250;
static_assert(kStatusHeadSize + kMaxNodes * kStatusNodeSize <= kMaxBodySize,
              "STATUS must fit one frame");

// Body encoders: write into `body` (at least kMaxBodySize bytes), return the length.
size_t encode_body(const Reading& m, uint8_t* body);
size_t encode_body(const Hello& m, uint8_t* body);
size_t encode_body(const Status& m, uint8_t* body);

// Body decoders: false if the length or a field is impossible for the type.
bool decode_body(const uint8_t* body, size_t len, Reading* out);
bool decode_body(const uint8_t* body, size_t len, Hello* out);
bool decode_body(const uint8_t* body, size_t len, Status* out);

// ---- ESP-NOW payload, node -> coordinator ----------------------------------------
constexpr size_t kNodePacketSize = 12;
constexpr uint8_t kPacketReading = 1;

struct NodePacket {
    uint8_t node_id;
    uint8_t role;
    uint16_t seq;
    uint32_t node_ms;
    int8_t rssi_dbm;
    uint8_t flags;
};

// Writes exactly kNodePacketSize bytes.
void encode_packet(const NodePacket& p, uint8_t* out);
bool decode_packet(const uint8_t* in, size_t len, NodePacket* out);

// Role a node id has by the project's convention: 1-4 reference, others target.
constexpr uint8_t role_for_id(uint8_t node_id) {
    return (node_id >= 1 && node_id <= 4) ? kRoleReference : kRoleTarget;
}

}  // namespace rssilink
