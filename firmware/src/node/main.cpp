// Node firmware (target and reference roles): the ESP8266 side of NodeHal.
// All logic lives in rssilink::NodeApp (firmware/lib); this file only wires it
// to the SDK. Role and id come from build flags (-DNODE_ID=..., platformio.ini).
#include <Arduino.h>
#include <ESP8266WiFi.h>
extern "C" {
#include <espnow.h>
#include <user_interface.h>
}
#if WITH_OTA
#include <ArduinoOTA.h>
#endif

#include "../common/esp_led.h"
#include "defaults.h"
#include "require_secrets.h"
#include "rssilink.h"

#ifndef NODE_ID
#error "build with -DNODE_ID=<id> (0 = target, 1-4 = references, 5+ = extra targets)"
#endif
static_assert(NODE_ID >= 0 && NODE_ID <= 31, "NODE_ID must be 0..31 (the coordinator's id mask)");
#ifdef NODE_ROLE
static_assert(NODE_ROLE == rssilink::role_for_id(NODE_ID),
              "NODE_ROLE disagrees with the id convention (1-4 reference, others target)");
#endif

namespace {

uint8_t coordinator_mac[6];
uint8_t pmk[16] = ESPNOW_PMK;
uint8_t lmk[16] = ESPNOW_LMK;

class EspNodeHal : public rssilink::NodeHal {
public:
    uint32_t millis() override { return ::millis(); }
    // Returns at once; the SDK associates in the background.
    void wifi_begin() override { WiFi.begin(WAP_SSID, WAP_PASSWORD); }
    bool wifi_associated() override { return WiFi.status() == WL_CONNECTED; }
    int8_t wifi_rssi() override { return static_cast<int8_t>(WiFi.RSSI()); }
    bool radio_send(const uint8_t* data, uint8_t len) override {
        return esp_now_send(coordinator_mac, const_cast<uint8_t*>(data), len) == 0;
    }
    void led(bool on) override { led_write(on); }
};

EspNodeHal hal;
rssilink::NodeApp app(hal, rssilink::NodeConfig{NODE_ID, rssilink::role_for_id(NODE_ID)});

// SDK context: record the outcome and return.
void on_sent(uint8_t* /*mac*/, uint8_t status) { app.on_send_done(status == 0); }

void start_espnow() {
    if (esp_now_init() != 0) ESP.restart();  // nothing works without it; the watchdog would follow
    esp_now_set_self_role(ESP_NOW_ROLE_CONTROLLER);
    esp_now_set_kok(pmk, sizeof pmk);
    // Channel 0: the channel the station is on, i.e. the WAP's.
    esp_now_add_peer(coordinator_mac, ESP_NOW_ROLE_SLAVE, 0, lmk, sizeof lmk);
    esp_now_register_send_cb(on_sent);
}

}  // namespace

void setup() {
    led_init();
    WiFi.persistent(false);          // no flash writes on every association
    WiFi.mode(WIFI_STA);
    WiFi.setAutoReconnect(false);    // NodeApp retries, with backoff
    WiFi.setSleepMode(WIFI_NONE_SLEEP);  // hear every beacon: RSSI stays fresh
    uint8_t mac[6];
    rssilink_mac(NODE_ID, mac);
    wifi_set_macaddr(STATION_IF, mac);
    rssilink_mac(DEFAULT_COORDINATOR_MAC_SUFFIX, coordinator_mac);
    start_espnow();
#if WITH_OTA
    char hostname[16];
    snprintf(hostname, sizeof hostname, "rssi-node-%d", NODE_ID);
    ArduinoOTA.setHostname(hostname);
    ArduinoOTA.setPassword(OTA_PASSWORD);
    ArduinoOTA.begin();
#endif
    app.setup();
}

void loop() {
    app.loop();
#if WITH_OTA
    ArduinoOTA.handle();
#endif
}
