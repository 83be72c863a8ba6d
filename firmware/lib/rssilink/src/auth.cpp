#include "auth.h"

#include <string.h>

namespace rssilink {

namespace {
// HMAC(master, label || suffix), label without its terminating zero.
void derive(const uint8_t master[kMasterKeySize], const char* label, const uint8_t* suffix,
            size_t suffix_len, uint8_t out[kSha256Size]) {
    uint8_t msg[40];
    const size_t n = strlen(label);
    memcpy(msg, label, n);
    if (suffix_len > 0) memcpy(msg + n, suffix, suffix_len);
    hmac_sha256(master, kMasterKeySize, msg, n + suffix_len, out);
}
}  // namespace

void derive_node_key(const uint8_t master[kMasterKeySize], uint8_t node_id,
                     uint8_t out[kNodeKeySize]) {
    derive(master, "rssilink/v2/node-key", &node_id, 1, out);
}

void derive_espnow_lmk(const uint8_t master[kMasterKeySize], uint8_t node_id,
                       uint8_t out[kEspNowKeySize]) {
    uint8_t full[kSha256Size];
    derive(master, "rssilink/v2/espnow-lmk", &node_id, 1, full);
    memcpy(out, full, kEspNowKeySize);
}

void derive_espnow_pmk(const uint8_t master[kMasterKeySize], uint8_t out[kEspNowKeySize]) {
    uint8_t full[kSha256Size];
    derive(master, "rssilink/v2/espnow-pmk", nullptr, 0, full);
    memcpy(out, full, kEspNowKeySize);
}

void seal(const HmacSha256Key& key, uint8_t* packet, size_t len_without_tag) {
    uint8_t full[kSha256Size];
    key.mac(packet, len_without_tag, full);
    memcpy(packet + len_without_tag, full, kTagSize);
}

bool verify(const HmacSha256Key& key, const uint8_t* packet, size_t len_with_tag) {
    if (len_with_tag < kTagSize) return false;
    uint8_t full[kSha256Size];
    key.mac(packet, len_with_tag - kTagSize, full);
    return equal_constant_time(full, packet + len_with_tag - kTagSize, kTagSize);
}

}  // namespace rssilink
