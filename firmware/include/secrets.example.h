// Copy to secrets.h (git-ignored) in this folder and change every value.
// The same file goes into every node, the coordinator and the soft-AP.
#pragma once

// The WAP the nodes associate with (a router on a fixed channel, or the `wap` env).
#define WAP_SSID "rssi-lab"
#define WAP_PASSWORD "change-this-passphrase"  // WPA2: 8..63 characters

// ESP-NOW encryption. PMK: the primary master key (esp_now_set_kok), LMK: the
// local master key of each peer (esp_now_add_peer). 16 bytes each.
#define ESPNOW_PMK {0x50, 0x4d, 0x4b, 0x2d, 0x63, 0x68, 0x61, 0x6e, \
                    0x67, 0x65, 0x2d, 0x6d, 0x65, 0x21, 0x21, 0x21}
#define ESPNOW_LMK {0x4c, 0x4d, 0x4b, 0x2d, 0x63, 0x68, 0x61, 0x6e, \
                    0x67, 0x65, 0x2d, 0x6d, 0x65, 0x21, 0x21, 0x21}

// Password for over-the-air updates (the *_ota envs).
#define OTA_PASSWORD "change-this-too"
