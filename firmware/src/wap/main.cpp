// Soft-AP firmware for labs without a router: an ESP8266 access point on a
// fixed channel with the standard beacon interval. It prints a one-line
// status every 5 s on its USB serial port (115200 baud) for a serial monitor.
#include <Arduino.h>
#include <ESP8266WiFi.h>

#include "../common/esp_led.h"
#include "defaults.h"
#include "require_secrets.h"

namespace {
uint32_t next_report_ms = 0;
}

void setup() {
    Serial.begin(DEFAULT_SERIAL_BAUD);
    led_init();
    WiFi.persistent(false);
    WiFi.mode(WIFI_AP);
    const bool up = WiFi.softAP(WAP_SSID, WAP_PASSWORD, DEFAULT_WAP_CHANNEL, 0,
                                DEFAULT_WAP_MAX_STATIONS, DEFAULT_WAP_BEACON_TU);
    Serial.printf("\nwap: %s ssid=%s channel=%u beacon=%u TU\n", up ? "up" : "FAILED", WAP_SSID,
                  DEFAULT_WAP_CHANNEL, DEFAULT_WAP_BEACON_TU);
}

// LED on steadily; one short blink per associated station every 5 s.
void loop() {
    const uint32_t now = millis();
    const uint8_t stations = WiFi.softAPgetStationNum();
    const uint32_t phase = now % 5000u;
    led_write(!(phase < stations * 300u && (phase / 150u) % 2u == 0u));
    if (static_cast<int32_t>(now - next_report_ms) >= 0) {
        next_report_ms = now + 5000u;
        Serial.printf("wap: channel=%u stations=%u uptime=%lus\n", WiFi.channel(), stations,
                      static_cast<unsigned long>(now / 1000u));
    }
}
