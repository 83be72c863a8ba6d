// Soft-AP firmware for labs without a router: an ESP8266 access point on a
// fixed channel with the standard beacon interval. It prints a one-line
// status every 5 s on its USB serial port (115200 baud) for a serial monitor.
#include <Arduino.h>
#include <ESP8266WiFi.h>

#include "../common/esp_led.h"
#include "defaults.h"
#include "led_pattern.h"
#include "require_secrets.h"

// The ESP8266 soft-AP serves at most 8 stations: with this env at most 8 nodes
// (a router is needed for the full 10 a coordinator takes).
static_assert(DEFAULT_WAP_MAX_STATIONS >= 1 && DEFAULT_WAP_MAX_STATIONS <= 8,
              "the ESP8266 soft-AP takes 1..8 stations");
static_assert(DEFAULT_WAP_CHANNEL >= 1 && DEFAULT_WAP_CHANNEL <= 13, "soft-AP channel 1..13");

namespace {
uint32_t next_report_ms = 0;
bool up = false;
}

void setup() {
    Serial.begin(DEFAULT_SERIAL_BAUD);
    led_init();
    WiFi.persistent(false);
    up = WiFi.mode(WIFI_AP) && WiFi.softAP(WAP_SSID, WAP_PASSWORD, DEFAULT_WAP_CHANNEL, 0,
                                           DEFAULT_WAP_MAX_STATIONS, DEFAULT_WAP_BEACON_TU);
    Serial.printf("\nwap: %s ssid=%s channel=%u beacon=%u TU max_stations=%u\n",
                  up ? "up" : "FAILED", WAP_SSID, DEFAULT_WAP_CHANNEL, DEFAULT_WAP_BEACON_TU,
                  DEFAULT_WAP_MAX_STATIONS);
}

// LED on steadily; one short blink per associated station every 5 s. Two short
// flashes a second: the soft-AP did not start.
void loop() {
    const uint32_t now = millis();
    const uint8_t stations = WiFi.softAPgetStationNum();
    const uint32_t phase = now % 5000u;
    if (up) {
        led_write(!(phase < stations * 300u && (phase / 150u) % 2u == 0u));
    } else {
        led_write(rssilink::fault_pattern(now));
    }
    if (static_cast<int32_t>(now - next_report_ms) >= 0) {
        next_report_ms = now + 5000u;
        Serial.printf("wap: %s channel=%d stations=%u uptime=%lus\n", up ? "up" : "FAILED",
                      static_cast<int>(WiFi.channel()), stations,
                      static_cast<unsigned long>(now / 1000u));
    }
}
