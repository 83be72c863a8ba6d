// Coordinator firmware: the ESP8266 side of CoordinatorHal. All logic lives in
// rssilink::CoordinatorApp (firmware/lib); this file wires it to the SDK.
#include <Arduino.h>
#include <ESP8266WiFi.h>
extern "C" {
#include <espnow.h>
#include <user_interface.h>
}

#include "../common/esp_led.h"
#include "defaults.h"
#include "require_secrets.h"
#include "rssilink.h"

namespace {

char wap_ssid[] = WAP_SSID;
uint8_t pmk[16] = ESPNOW_PMK;
uint8_t lmk[16] = ESPNOW_LMK;

class EspCoordinatorHal : public rssilink::CoordinatorHal {
public:
    uint32_t millis() override { return ::millis(); }
    // Asynchronous, for our SSID only; loop() keeps running meanwhile.
    void scan_start() override {
        WiFi.scanNetworks(true, false, 0, reinterpret_cast<uint8_t*>(wap_ssid));
    }
    int scan_poll() override {
        const int8_t found = WiFi.scanComplete();
        if (found == WIFI_SCAN_RUNNING) return -1;
        int channel = 0;
        for (int8_t i = 0; i < found; ++i) {
            if (WiFi.SSID(i) == wap_ssid) channel = WiFi.channel(i);
        }
        WiFi.scanDelete();
        return channel;
    }
    void set_channel(uint8_t channel) override { wifi_set_channel(channel); }
    size_t serial_writable() override { return static_cast<size_t>(Serial.availableForWrite()); }
    size_t serial_write(const uint8_t* data, size_t len) override { return Serial.write(data, len); }
    int serial_read() override { return Serial.read(); }
    void led(bool on) override { led_write(on); }
};

EspCoordinatorHal hal;
rssilink::CoordinatorApp app(hal, rssilink::CoordinatorConfig{});

// SDK context: copy into the ring buffer and return (CoordinatorApp does nothing else).
void on_received(uint8_t* mac, uint8_t* data, uint8_t len) { app.on_radio_receive(mac, data, len); }

void start_espnow() {
    if (esp_now_init() != 0) ESP.restart();
    esp_now_set_self_role(ESP_NOW_ROLE_SLAVE);
    esp_now_set_kok(pmk, sizeof pmk);
    // Every configured node is an encrypted peer; frames from anyone else are
    // rejected (and counted) by CoordinatorApp.
    for (uint8_t id = 0; id <= rssilink::kMaxNodeId; ++id) {
        if (!(DEFAULT_NODE_ID_MASK & (1ul << id))) continue;
        uint8_t mac[6];
        rssilink_mac(id, mac);
        esp_now_add_peer(mac, ESP_NOW_ROLE_CONTROLLER, 0, lmk, sizeof lmk);
    }
    esp_now_register_recv_cb(on_received);
}

}  // namespace

void setup() {
    Serial.begin(DEFAULT_SERIAL_BAUD);
    Serial.setDebugOutput(false);  // SDK messages would share the binary stream
    led_init();
    WiFi.persistent(false);
    WiFi.mode(WIFI_STA);
    WiFi.disconnect();  // a station that never associates: ESP-NOW on a channel we choose
    uint8_t mac[6];
    rssilink_mac(DEFAULT_COORDINATOR_MAC_SUFFIX, mac);
    wifi_set_macaddr(STATION_IF, mac);
    start_espnow();
    app.setup();
}

void loop() { app.loop(); }
