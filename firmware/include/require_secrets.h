// Site secrets (WAP credentials, the master key) live in a git-ignored
// secrets.h; every firmware role includes this header to get them. It stops
// the build when secrets.h is missing, incomplete, from firmware 1.x, or still
// holds the example values -- unless RSSI_BENCH_SECRETS=1 says the build is a
// bench test (the host's glue type-check sets it; never flash such an image).
#pragma once

#if __has_include("secrets.h")
#include "secrets.h"
#else
#error "firmware/include/secrets.h is missing: copy firmware/include/secrets.example.h to firmware/include/secrets.h and set your WAP SSID/password and master key"
#endif

#if !defined(WAP_SSID) || !defined(WAP_PASSWORD) || !defined(RSSILINK_MASTER_KEY)
#error "firmware/include/secrets.h must define WAP_SSID, WAP_PASSWORD and RSSILINK_MASTER_KEY (see secrets.example.h)"
#endif
#if defined(ESPNOW_PMK) || defined(ESPNOW_LMK) || defined(OTA_PASSWORD)
#error "secrets.h is from firmware 1.x: ESPNOW_PMK/ESPNOW_LMK are now derived from RSSILINK_MASTER_KEY and OTA_PASSWORD comes from the RSSI_OTA_PASSWORD environment variable (see secrets.example.h)"
#endif

#ifndef RSSI_BENCH_SECRETS
#define RSSI_BENCH_SECRETS 0
#endif

namespace rssilink_secrets {
constexpr unsigned char kMasterKey[] = RSSILINK_MASTER_KEY;
static_assert(sizeof kMasterKey == 32, "RSSILINK_MASTER_KEY must be exactly 32 bytes");
static_assert(sizeof(WAP_PASSWORD) >= 9 && sizeof(WAP_PASSWORD) <= 64,
              "WAP_PASSWORD must be 8..63 characters (WPA2-PSK)");

// The example file's values, to refuse them (they are public).
constexpr unsigned char kExampleMasterKey[] = {
    0x65, 0x78, 0x61, 0x6d, 0x70, 0x6c, 0x65, 0x2d, 0x6d, 0x61, 0x73, 0x74, 0x65, 0x72, 0x2d, 0x6b,
    0x65, 0x79, 0x2d, 0x63, 0x68, 0x61, 0x6e, 0x67, 0x65, 0x2d, 0x6d, 0x65, 0x21, 0x21, 0x21, 0x21};
constexpr bool same_bytes(const unsigned char* a, const unsigned char* b, unsigned n) {
    return n == 0 || (*a == *b && same_bytes(a + 1, b + 1, n - 1));
}
constexpr bool same_text(const char* a, const char* b) {
    return *a == *b && (*a == '\0' || same_text(a + 1, b + 1));
}
constexpr bool all_equal(const unsigned char* a, unsigned n) {
    return n <= 1 || (a[0] == a[1] && all_equal(a + 1, n - 1));
}
constexpr bool kIsExample = same_bytes(kMasterKey, kExampleMasterKey, 32) ||
                            same_text(WAP_PASSWORD, "change-this-passphrase");
}  // namespace rssilink_secrets

#if !RSSI_BENCH_SECRETS
#ifdef RSSILINK_EXAMPLE_SECRETS
#error "firmware/include/secrets.h is still the example: set your own WAP password and master key, then delete its RSSILINK_EXAMPLE_SECRETS line (a bench-only build may pass -DRSSI_BENCH_SECRETS=1)"
#endif
static_assert(!rssilink_secrets::kIsExample,
              "secrets.h holds the example master key or WAP password: they are public, set your own");
static_assert(!rssilink_secrets::all_equal(rssilink_secrets::kMasterKey, 32),
              "RSSILINK_MASTER_KEY is one byte repeated: use 32 random bytes");
#endif
