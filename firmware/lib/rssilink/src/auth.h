// Message authentication of the radio link (docs/protocol.md, section 2).
//
// ESP-NOW's CCMP cannot be relied on for integrity on the ESP8266: the SDK
// hands unencrypted frames from a MAC registered as an encrypted peer to the
// receive callback with nothing to tell them apart. So every payload carries
// its own tag: HMAC-SHA256 under a per-node key, truncated to 64 bits.
//
// Keys are derived from one 32-byte site master key (secrets.h):
//   node key  = HMAC-SHA256(master, "rssilink/v2/node-key"  || id)
//   ESP-NOW LMK of a node = HMAC-SHA256(master, "rssilink/v2/espnow-lmk" || id)[0..15]
//   ESP-NOW PMK          = HMAC-SHA256(master, "rssilink/v2/espnow-pmk")[0..15]
// so no two nodes share a key, and a frame of one node cannot pass as another's.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "sha256.h"

namespace rssilink {

constexpr size_t kMasterKeySize = 32;
constexpr size_t kNodeKeySize = 32;
constexpr size_t kEspNowKeySize = 16;
constexpr size_t kTagSize = 8;    // 2^-64 per forgery attempt
constexpr size_t kNonceSize = 8;  // the coordinator's challenge

void derive_node_key(const uint8_t master[kMasterKeySize], uint8_t node_id,
                     uint8_t out[kNodeKeySize]);
void derive_espnow_lmk(const uint8_t master[kMasterKeySize], uint8_t node_id,
                       uint8_t out[kEspNowKeySize]);
void derive_espnow_pmk(const uint8_t master[kMasterKeySize], uint8_t out[kEspNowKeySize]);

// The tag of a packet is over every byte before it (version and kind included,
// so a tag made for one kind of packet never verifies as another).
void seal(const HmacSha256Key& key, uint8_t* packet, size_t len_without_tag);
bool verify(const HmacSha256Key& key, const uint8_t* packet, size_t len_with_tag);

}  // namespace rssilink
