// Station MAC setup shared by the node and coordinator glue.
#pragma once
#include <string.h>

extern "C" {
#include <user_interface.h>
}

// Sets the station MAC and reads it back: wifi_set_macaddr() can fail (wrong
// mode, or a MAC the SDK refuses) and then every frame would go out from the
// chip's own MAC and be refused by the coordinator with no other sign.
inline bool set_station_mac(const uint8_t mac[6], uint8_t actual[6]) {
    uint8_t want[6];
    memcpy(want, mac, 6);
    const bool set = wifi_set_macaddr(STATION_IF, want);
    const bool read = wifi_get_macaddr(STATION_IF, actual);
    if (!read) memset(actual, 0, 6);
    return set && read && memcmp(actual, mac, 6) == 0;
}
