// Site secrets (WAP credentials, ESP-NOW keys) live in a git-ignored
// secrets.h; every firmware role includes this header to get them.
#pragma once

#if __has_include("secrets.h")
#include "secrets.h"
#else
#error "firmware/include/secrets.h is missing: copy firmware/include/secrets.example.h to firmware/include/secrets.h and set your WAP SSID/password and ESP-NOW keys"
#endif

#if !defined(WAP_SSID) || !defined(WAP_PASSWORD) || !defined(ESPNOW_PMK) || !defined(ESPNOW_LMK)
#error "firmware/include/secrets.h must define WAP_SSID, WAP_PASSWORD, ESPNOW_PMK and ESPNOW_LMK (see secrets.example.h)"
#endif
