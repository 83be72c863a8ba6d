// The on-board status LED (NodeMCU: GPIO2, active low).
#pragma once
#include <Arduino.h>

#include "defaults.h"

inline void led_init() { pinMode(DEFAULT_LED_PIN, OUTPUT); }

inline void led_write(bool on) {
    const bool level = DEFAULT_LED_ACTIVE_LOW ? !on : on;
    digitalWrite(DEFAULT_LED_PIN, level ? HIGH : LOW);
}

// Locally administered station MAC of a node id (or the coordinator's suffix).
inline void rssilink_mac(uint8_t suffix, uint8_t mac[6]) {
    const uint8_t prefix[5] = DEFAULT_MAC_PREFIX;
    for (int i = 0; i < 5; ++i) mac[i] = prefix[i];
    mac[5] = suffix;
}
