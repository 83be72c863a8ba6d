// The on-board status LED (NodeMCU: GPIO2, active low).
#pragma once
#include <Arduino.h>

#include "defaults.h"

inline void led_init() { pinMode(DEFAULT_LED_PIN, OUTPUT); }

inline void led_write(bool on) {
    const bool level = DEFAULT_LED_ACTIVE_LOW ? !on : on;
    digitalWrite(DEFAULT_LED_PIN, level ? HIGH : LOW);
}
