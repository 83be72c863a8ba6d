// Coordinator firmware: the ESP8266 side of CoordinatorHal. All logic lives in
// rssilink::CoordinatorApp (firmware/lib); this file wires it to the SDK and
// checks every SDK call (failures: HEALTH.faults on the serial link, and the
// LED double-flashes).
#include <Arduino.h>
#include <ESP8266WiFi.h>
extern "C" {
#include <espnow.h>
#include <user_interface.h>
}

#include "../common/esp_led.h"
#include "../common/esp_station.h"
#include "defaults.h"
#include "require_secrets.h"
#include "rssilink.h"

namespace {

char wap_ssid[] = WAP_SSID;
const uint8_t kMasterKey[rssilink::kMasterKeySize] = RSSILINK_MASTER_KEY;
#ifdef WAP_BSSID
const uint8_t kWapBssid[6] = WAP_BSSID;
#endif

class EspCoordinatorHal : public rssilink::CoordinatorHal {
public:
    uint32_t millis() override { return ::millis(); }
    // Asynchronous, for our SSID only; loop() keeps running meanwhile.
    bool scan_start() override {
        return WiFi.scanNetworks(true, false, 0, reinterpret_cast<uint8*>(wap_ssid)) ==
               WIFI_SCAN_RUNNING;
    }
    // The channels the SSID was found on, strongest first (only the configured
    // BSSID's with WAP_BSSID): the nodes join one BSSID, which is not always the
    // last or the strongest match here; CoordinatorApp tries them in turn.
    int scan_poll(uint8_t* channels, size_t cap) override {
        const int8_t found = WiFi.scanComplete();
        if (found == WIFI_SCAN_RUNNING) return -1;
        struct Candidate {
            uint8_t channel;
            int32_t rssi;
        } c[rssilink::kScanCandidates];
        size_t n = 0;
        for (int8_t i = 0; i < found; ++i) {  // WIFI_SCAN_FAILED (< 0): nothing found
            if (!(WiFi.SSID(i) == wap_ssid)) continue;
#ifdef WAP_BSSID
            if (memcmp(WiFi.BSSID(i), kWapBssid, sizeof kWapBssid) != 0) continue;
#endif
            const int32_t ch = WiFi.channel(i), rssi = WiFi.RSSI(i);
            if (ch < 1 || ch > 14) continue;
            size_t at = 0, weakest = 0;
            for (; at < n && c[at].channel != ch; ++at) {
                if (c[at].rssi < c[weakest].rssi) weakest = at;
            }
            if (at < n) {
                if (rssi > c[at].rssi) c[at].rssi = rssi;  // the strongest BSSID on a channel
            } else if (n < rssilink::kScanCandidates) {
                c[n++] = Candidate{static_cast<uint8_t>(ch), rssi};
            } else if (rssi > c[weakest].rssi) {
                c[weakest] = Candidate{static_cast<uint8_t>(ch), rssi};
            }
        }
        WiFi.scanDelete();
        for (size_t i = 1; i < n; ++i) {  // strongest first
            const Candidate x = c[i];
            size_t k = i;
            for (; k > 0 && c[k - 1].rssi < x.rssi; --k) c[k] = c[k - 1];
            c[k] = x;
        }
        if (n > cap) n = cap;
        for (size_t i = 0; i < n; ++i) channels[i] = c[i].channel;
        return static_cast<int>(n);
    }
    bool set_channel(uint8_t channel) override { return wifi_set_channel(channel); }
    bool radio_send(uint8_t node_id, const uint8_t* data, uint8_t len) override {
        uint8_t mac[6];
        rssilink::node_mac(node_id, mac);
        return esp_now_send(mac, const_cast<uint8_t*>(data), len) == 0;
    }
    void random_bytes(uint8_t* out, size_t len) override { ESP.random(out, len); }
    size_t serial_writable() override { return static_cast<size_t>(Serial.availableForWrite()); }
    size_t serial_write(const uint8_t* data, size_t len) override { return Serial.write(data, len); }
    int serial_read() override { return Serial.read(); }
    void led(bool on) override { led_write(on); }
};

rssilink::CoordinatorConfig make_config() {
    rssilink::CoordinatorConfig config;
    memcpy(config.master_key, kMasterKey, sizeof kMasterKey);
    return config;
}

EspCoordinatorHal hal;
rssilink::CoordinatorApp app(hal, make_config());

// SDK context: filter by MAC, copy into the ring buffer and return.
void on_received(uint8_t* mac, uint8_t* data, uint8_t len) { app.on_radio_receive(mac, data, len); }

uint32_t start_espnow() {
    if (esp_now_init() != 0) return rssilink::kFaultEspNowInit;  // nothing below can work
    uint32_t faults = 0;
    // COMBO: receives readings, sends challenges.
    if (esp_now_set_self_role(ESP_NOW_ROLE_COMBO) != 0) faults |= rssilink::kFaultEspNowRole;
    uint8_t key[rssilink::kEspNowKeySize];
    rssilink::derive_espnow_pmk(kMasterKey, key);
    if (esp_now_set_kok(key, sizeof key) != 0) faults |= rssilink::kFaultEspNowKok;
    // Every configured node is an encrypted peer with its own LMK. Encryption
    // keeps readings private; it does not keep anyone from sending from a
    // node's MAC on this chip, so CoordinatorApp checks every packet's tag.
    for (uint8_t id = 0; id <= rssilink::kMaxNodeId; ++id) {
        if (!(DEFAULT_NODE_ID_MASK & (1ul << id))) continue;
        uint8_t mac[6];
        rssilink::node_mac(id, mac);
        rssilink::derive_espnow_lmk(kMasterKey, id, key);
        if (esp_now_add_peer(mac, ESP_NOW_ROLE_COMBO, 0, key, sizeof key) != 0) {
            faults |= rssilink::kFaultEspNowPeer;
        }
    }
    if (esp_now_register_recv_cb(on_received) != 0) faults |= rssilink::kFaultEspNowCallback;
    return faults;
}

}  // namespace

void setup() {
    Serial.begin(DEFAULT_SERIAL_BAUD);
    Serial.setDebugOutput(false);  // SDK messages would share the binary stream
    led_init();
    uint32_t faults = 0;
    WiFi.persistent(false);
    if (!WiFi.mode(WIFI_STA)) faults |= rssilink::kFaultWifiMode;
    // A station that never associates: ESP-NOW on a channel we choose. The
    // result only says whether there was an association to drop.
    (void)WiFi.disconnect();
    uint8_t mac[6], actual[6];
    rssilink::coordinator_mac(mac);
    if (!set_station_mac(mac, actual)) faults |= rssilink::kFaultMacAddress;
    app.set_station_mac(actual);  // HELLO shows the MAC the radio really uses
    faults |= start_espnow();
    app.set_fault(faults);
    app.setup();
}

void loop() { app.loop(); }
