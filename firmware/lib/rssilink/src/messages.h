// The messages of both links and their body layouts (docs/protocol.md).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rssilink {

constexpr uint8_t kProtocolVersion = 1;  // serial frames, coordinator <-> CCU
// ESP-NOW payloads: 2 authenticated and replay-proof; 3 adds one layout, a
// reading with the node's heading (a gyro node), under version byte 3. Every other
// payload (readings without heading, challenges, answers) still carries 2, so
// nodes without a gyro and coordinators of link version 2 interoperate unchanged.
constexpr uint8_t kLinkVersion = 3;
constexpr uint8_t kLinkVersionBase = 2;

enum MsgType : uint8_t {
    kMsgReading = 0x01,
    kMsgHello = 0x02,
    kMsgStatus = 0x03,
    kMsgHealth = 0x04,  // sent after STATUS only when it has something to report
    kMsgHeading = 0x05,  // after a READING that carried a heading (firmware >= 2.1)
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

constexpr uint16_t kHeadingCentiDegrees = 36000;  // headings are 0 .. 35999 cdeg

// A node's heading, sent right after the READING it came with (same node_id,
// seq, node_ms and coord_ms), so a CCU that predates it keeps every reading.
struct Heading {
    uint8_t node_id;
    uint16_t seq;
    uint32_t node_ms;
    uint16_t heading_cdeg;  // 0 .. 35999, counter-clockwise, from the node's boot heading
    uint8_t heading_flags;  // HeadingFlag (gyro_heading.h)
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

// What the coordinator refused and which of its setup calls failed (HEALTH,
// docs/protocol.md). STATUS.rejected = unknown_mac + malformed + bad_tag + replayed + stale.
struct Health {
    uint32_t coord_ms;
    uint32_t faults;               // FaultBit mask: SDK calls that failed at setup or since
    uint32_t unknown_mac;          // sender MAC outside the allow-list (never took a ring slot)
    uint32_t malformed;            // wrong length, version, kind, or id/role not the MAC's
    uint32_t bad_tag;              // authentication tag did not verify: forged or damaged
    uint32_t replayed;             // authentic but old: counter not above the last, stale nonce,
                                   // or a session the node did not confirm
    uint32_t stale;                // authentic and new, but delayed beyond DEFAULT_MAX_READING_DELAY_MS
    uint32_t unconfirmed_dropped;  // readings of an unconfirmed session dropped (full, expired)
    uint32_t challenges_sent;
    uint32_t confirms_accepted;
    uint32_t hello_requests_deferred;  // HELLO_REQUESTs answered late or coalesced (rate limit)
};

// Setup or runtime calls into the SDK that failed (Health.faults; the status LED
// double-flashes while any is set).
enum FaultBit : uint32_t {
    kFaultWifiMode = 1u << 0,       // WiFi.mode()
    kFaultMacAddress = 1u << 1,     // wifi_set_macaddr(), or the MAC read back differs
    kFaultEspNowInit = 1u << 2,     // esp_now_init()
    kFaultEspNowRole = 1u << 3,     // esp_now_set_self_role()
    kFaultEspNowKok = 1u << 4,      // esp_now_set_kok()
    kFaultEspNowPeer = 1u << 5,     // esp_now_add_peer() for some node
    kFaultEspNowCallback = 1u << 6, // esp_now_register_*_cb()
    kFaultChannel = 1u << 7,        // wifi_set_channel()
    kFaultScan = 1u << 8,           // an asynchronous scan did not start
};

constexpr size_t kReadingBodySize = 14;
constexpr size_t kHeadingBodySize = 14;
constexpr size_t kHelloBodySize = 20;
constexpr size_t kStatusHeadSize = 18;
constexpr size_t kStatusNodeSize = 21;
constexpr size_t kHealthBodySize = 44;
constexpr size_t kMaxBodySize = 250;
static_assert(kStatusHeadSize + kMaxNodes * kStatusNodeSize <= kMaxBodySize,
              "STATUS must fit one frame");

// Body encoders: write into `body` (at least kMaxBodySize bytes), return the length.
size_t encode_body(const Reading& m, uint8_t* body);
size_t encode_body(const Hello& m, uint8_t* body);
size_t encode_body(const Status& m, uint8_t* body);
size_t encode_body(const Health& m, uint8_t* body);
size_t encode_body(const Heading& m, uint8_t* body);

// Body decoders: false if the length or a field is impossible for the type.
bool decode_body(const uint8_t* body, size_t len, Reading* out);
bool decode_body(const uint8_t* body, size_t len, Hello* out);
bool decode_body(const uint8_t* body, size_t len, Status* out);
bool decode_body(const uint8_t* body, size_t len, Health* out);
bool decode_body(const uint8_t* body, size_t len, Heading* out);

// ---- ESP-NOW payloads (docs/protocol.md, section 2) ------------------------------
// Every payload: link version | kind | fields | 8-byte tag (auth.h) over all before it.
enum PacketKind : uint8_t {
    kPacketReading = 1,    // node -> coordinator
    kPacketChallenge = 2,  // coordinator -> node: "which session are you in?"
    kPacketConfirm = 3,    // node -> coordinator: the answer, bound to the challenge's nonce
};
constexpr size_t kReadingPacketSize = 28;
constexpr size_t kHeadingReadingPacketSize = 32;  // link version 3
constexpr size_t kChallengePacketSize = 20;
constexpr size_t kConfirmPacketSize = 32;
constexpr size_t kMaxPacketSize = 32;

// A node picks a random session id at every boot; counter counts its readings
// within the session (0, 1, ...; 32 bits last 6.8 years at 20 Hz).
struct NodePacket {
    uint8_t node_id;
    uint8_t role;
    uint16_t seq;
    uint32_t node_ms;
    int8_t rssi_dbm;
    uint8_t flags;
    uint32_t session;
    uint32_t counter;
    // Link version 3 only: a reading of a node with a gyro.
    bool has_heading = false;
    uint16_t heading_cdeg = 0;
    uint8_t heading_flags = 0;
};

struct Challenge {
    uint8_t node_id;
    uint8_t nonce[8];
};

// counter: the counter the node's next reading will carry; node_ms: the node's
// millis() when it answered (a fresh anchor for the readings' clock).
struct Confirm {
    uint8_t node_id;
    uint32_t session;
    uint32_t counter;
    uint32_t node_ms;
    uint8_t nonce[8];
};

// Encoders write the whole packet, tag included, and return its size. Decoders
// check the layout only (size, version, kind, role); the caller verifies the tag
// with the sender's key (auth.h verify()).
class HmacSha256Key;
size_t encode_packet(const NodePacket& p, const HmacSha256Key& key, uint8_t* out);
size_t encode_packet(const Challenge& c, const HmacSha256Key& key, uint8_t* out);
size_t encode_packet(const Confirm& c, const HmacSha256Key& key, uint8_t* out);
bool decode_packet(const uint8_t* in, size_t len, NodePacket* out);
bool decode_packet(const uint8_t* in, size_t len, Challenge* out);
bool decode_packet(const uint8_t* in, size_t len, Confirm* out);
// The kind byte of a payload, 0 if it is not one of the layouts this link
// knows (version 2: every kind; version 3: the reading with heading).
inline uint8_t packet_kind(const uint8_t* in, size_t len) {
    if (len < 2) return 0;
    if (in[0] == kLinkVersionBase) return in[1];
    return (in[0] == kLinkVersion && in[1] == kPacketReading) ? in[1] : 0;
}

// Role a node id has by the project's convention: 1-4 reference, others target.
constexpr uint8_t role_for_id(uint8_t node_id) {
    return (node_id >= 1 && node_id <= 4) ? kRoleReference : kRoleTarget;
}

}  // namespace rssilink
