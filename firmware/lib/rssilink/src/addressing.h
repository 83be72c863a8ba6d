// The one MAC rule of the testbed, used by the firmware glue, the coordinator's
// allow-list and the SIL: every node's station MAC is DEFAULT_MAC_PREFIX + its
// id, the coordinator's is the prefix + DEFAULT_COORDINATOR_MAC_SUFFIX.
// A MAC is no proof of identity (anyone can send from any MAC); it only routes
// a frame to the key it must be authenticated with (auth.h).
#pragma once
#include <stdint.h>
#include <string.h>

#include "defaults.h"
#include "messages.h"

namespace rssilink {

inline constexpr uint8_t kMacPrefix[5] = DEFAULT_MAC_PREFIX;
constexpr uint8_t kCoordinatorMacSuffix = DEFAULT_COORDINATOR_MAC_SUFFIX;
static_assert(kCoordinatorMacSuffix > kMaxNodeId, "the coordinator's suffix must not be a node id");
static_assert((kMacPrefix[0] & 0x03) == 0x02,
              "the prefix must be a locally administered unicast address");

inline void make_mac(uint8_t suffix, uint8_t mac[6]) {
    memcpy(mac, kMacPrefix, sizeof kMacPrefix);
    mac[5] = suffix;
}
inline void node_mac(uint8_t node_id, uint8_t mac[6]) { make_mac(node_id, mac); }
inline void coordinator_mac(uint8_t mac[6]) { make_mac(kCoordinatorMacSuffix, mac); }

// The node id a MAC claims, or -1 when it is not one of the testbed's node MACs.
inline int node_id_of_mac(const uint8_t mac[6]) {
    if (memcmp(mac, kMacPrefix, sizeof kMacPrefix) != 0 || mac[5] > kMaxNodeId) return -1;
    return mac[5];
}
inline bool is_coordinator_mac(const uint8_t mac[6]) {
    return memcmp(mac, kMacPrefix, sizeof kMacPrefix) == 0 && mac[5] == kCoordinatorMacSuffix;
}

constexpr unsigned count_bits(uint32_t mask) {
    unsigned n = 0;
    for (; mask; mask &= mask - 1) ++n;
    return n;
}
// The ESP8266 SDK takes at most 10 encrypted ESP-NOW peers in station mode
// (kMaxNodes), although the id mask has room for 32 ids.
constexpr bool node_mask_fits(uint32_t mask) { return mask != 0 && count_bits(mask) <= kMaxNodes; }

}  // namespace rssilink
