// Copy to secrets.h (git-ignored) in this folder, change every value, and
// delete the RSSILINK_EXAMPLE_SECRETS line: the build refuses these example
// values (see require_secrets.h). The same file goes into every node, the
// coordinator and the soft-AP.
#pragma once

// The WAP the nodes associate with (a router on a fixed channel, or the `wap` env).
#define WAP_SSID "rssi-lab"
#define WAP_PASSWORD "change-this-passphrase"  // WPA2: 8..63 characters
// Optional: the BSSID of the WAP (when several access points carry the SSID).
// Nodes then join only it, and the coordinator follows its channel.
// #define WAP_BSSID {0x12, 0x34, 0x56, 0x78, 0x9a, 0xbc}

// The site master key: 32 random bytes, e.g. from
//   python3 -c "import os; print(', '.join(f'0x{b:02x}' for b in os.urandom(32)))"
// Every node's authentication key and ESP-NOW LMK, and the PMK, are derived
// from it (firmware/lib/rssilink/src/auth.h). Anyone who has it can forge
// readings: keep secrets.h off shared drives and out of git.
#define RSSILINK_MASTER_KEY                                                               \
    {0x65, 0x78, 0x61, 0x6d, 0x70, 0x6c, 0x65, 0x2d, 0x6d, 0x61, 0x73, 0x74, 0x65, 0x72, \
     0x2d, 0x6b, 0x65, 0x79, 0x2d, 0x63, 0x68, 0x61, 0x6e, 0x67, 0x65, 0x2d, 0x6d, 0x65, \
     0x21, 0x21, 0x21, 0x21}

// The OTA password is not kept here: set RSSI_OTA_PASSWORD in the environment
// for the *_ota envs (platformio.ini); the image gets only its MD5.

// Delete this line once every value above is your own.
#define RSSILINK_EXAMPLE_SECRETS 1
