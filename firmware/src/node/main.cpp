// Node firmware (target and reference roles): the ESP8266 side of NodeHal.
// All logic lives in rssilink::NodeApp (firmware/lib); this file only wires it
// to the SDK and checks every SDK call. Role and id come from build flags
// (-DNODE_ID=..., platformio.ini).
#include <Arduino.h>
#include <ESP8266WiFi.h>
extern "C" {
#include <espnow.h>
#include <user_interface.h>
}
#if WITH_GYRO
#include <Wire.h>
#endif
#if WITH_OTA
#include <ArduinoOTA.h>
#ifndef OTA_PASSWORD_MD5
#error "an OTA build needs OTA_PASSWORD_MD5: export RSSI_OTA_PASSWORD=... before `pio run -e target_node_ota` (firmware/tools/ota_password.py hashes it; the same variable authenticates the upload)"
#endif
#endif

#include "../common/esp_led.h"
#include "../common/esp_station.h"
#include "defaults.h"
#include "require_secrets.h"
#include "rssilink.h"

#ifndef NODE_ID
#error "build with -DNODE_ID=<id> (0 = target, 1-4 = references, 5+ = extra targets)"
#endif
static_assert(NODE_ID >= 0 && NODE_ID <= 31,
              "NODE_ID must be 0..31 (the coordinator's id mask)");
#if WITH_GYRO
static_assert(rssilink::role_for_id(NODE_ID) == rssilink::kRoleTarget,
              "WITH_GYRO: the heading is the robot's, so only a target node carries a gyro");
#endif
#ifdef NODE_ROLE
static_assert(NODE_ROLE == rssilink::role_for_id(NODE_ID),
              "NODE_ROLE disagrees with the id convention (1-4 reference, others target)");
#endif

namespace {

const uint8_t kMasterKey[rssilink::kMasterKeySize] = RSSILINK_MASTER_KEY;
#ifdef WAP_BSSID
const uint8_t kWapBssid[6] = WAP_BSSID;
#endif
uint8_t coordinator_addr[6];

// Association, not WL_CONNECTED: WiFi.status() reports WL_CONNECTED only once
// DHCP has given the station an address (STATION_GOT_IP), but RSSI is valid
// from association on, and a WAP without DHCP never gives one. The SDK's
// connect/disconnect events say exactly "associated". They arrive in the SDK's
// task context; the handler only stores a flag.
volatile bool associated = false;
WiFiEventHandler on_connected, on_disconnected;  // the core drops a handler whose handle dies
// WiFi.begin() returns WL_CONNECT_FAILED when the SDK refuses the station
// configuration itself (an SSID or passphrase of an impossible length): no
// retry can help, so it is a fault, shown from the next loop() on.
bool begin_refused = false;

class EspNodeHal : public rssilink::NodeHal {
public:
    uint32_t millis() override { return ::millis(); }
    // Returns at once; the SDK associates in the background.
    void wifi_begin() override {
#ifdef WAP_BSSID
        // Pinned to the BSSID the coordinator follows.
        const wl_status_t started = WiFi.begin(WAP_SSID, WAP_PASSWORD, 0, kWapBssid);
#else
        const wl_status_t started = WiFi.begin(WAP_SSID, WAP_PASSWORD);
#endif
        if (started == WL_CONNECT_FAILED) begin_refused = true;
    }
    bool wifi_associated() override { return associated; }
    int8_t wifi_rssi() override { return WiFi.RSSI(); }
    bool radio_send(const uint8_t* data, uint8_t len) override {
        return esp_now_send(coordinator_addr, const_cast<uint8_t*>(data), len) == 0;
    }
    uint32_t random32() override { return ESP.random(); }  // the hardware RNG
    void led(bool on) override { led_write(on); }
};

rssilink::NodeConfig make_config() {
    rssilink::NodeConfig config{NODE_ID, rssilink::role_for_id(NODE_ID)};
    rssilink::derive_node_key(kMasterKey, NODE_ID, config.node_key);
    return config;
}

EspNodeHal hal;
#if WITH_GYRO
// The gyro's registers over the core's Wire (blocking for one transfer, about
// 0.1 ms at 400 kHz, bounded by the clock-stretch limit; called from loop() only).
class WireBus : public rssilink::I2cBus {
public:
    bool write_register(uint8_t address, uint8_t reg, uint8_t value) override {
        Wire.beginTransmission(address);
        if (Wire.write(reg) != 1 || Wire.write(value) != 1) return false;
        return Wire.endTransmission(true) == 0;  // 0: acknowledged
    }
    bool read_registers(uint8_t address, uint8_t reg, uint8_t* out, size_t len) override {
        Wire.beginTransmission(address);
        if (Wire.write(reg) != 1 || Wire.endTransmission(false) != 0) return false;  // repeated start
        if (Wire.requestFrom(address, len, true) != len) return false;
        for (size_t i = 0; i < len; ++i) {
            const int b = Wire.read();
            if (b < 0) return false;
            out[i] = static_cast<uint8_t>(b);
        }
        return true;
    }
};
WireBus wire_bus;
rssilink::GyroHeading gyro(wire_bus, rssilink::GyroConfig{});
rssilink::NodeApp app(hal, make_config(), &gyro);
#else
rssilink::NodeApp app(hal, make_config());
#endif

// SDK context: record the outcome / copy into the mailbox, and return.
void on_sent(uint8_t* /*mac*/, uint8_t status) { app.on_send_done(status == 0); }
void on_received(uint8_t* mac, uint8_t* data, uint8_t len) { app.on_radio_receive(mac, data, len); }

uint32_t start_espnow() {
    if (esp_now_init() != 0) return rssilink::kFaultEspNowInit;  // nothing below can work
    uint32_t faults = 0;
    // COMBO: the node sends readings and receives the coordinator's challenges.
    if (esp_now_set_self_role(ESP_NOW_ROLE_COMBO) != 0) faults |= rssilink::kFaultEspNowRole;
    // CCMP keeps the readings private on the air; it does not authenticate the
    // sender on this chip (auth.h), the packets' own tags do.
    uint8_t pmk[rssilink::kEspNowKeySize], lmk[rssilink::kEspNowKeySize];
    rssilink::derive_espnow_pmk(kMasterKey, pmk);
    rssilink::derive_espnow_lmk(kMasterKey, NODE_ID, lmk);
    if (esp_now_set_kok(pmk, sizeof pmk) != 0) faults |= rssilink::kFaultEspNowKok;
    // Channel 0: the channel the station is on, i.e. the WAP's.
    if (esp_now_add_peer(coordinator_addr, ESP_NOW_ROLE_COMBO, 0, lmk, sizeof lmk) != 0) {
        faults |= rssilink::kFaultEspNowPeer;
    }
    if (esp_now_register_send_cb(on_sent) != 0 || esp_now_register_recv_cb(on_received) != 0) {
        faults |= rssilink::kFaultEspNowCallback;
    }
    return faults;
}

}  // namespace

void setup() {
    led_init();
    uint32_t faults = 0;
    WiFi.persistent(false);  // no flash writes on every association
    if (!WiFi.mode(WIFI_STA) || !WiFi.setAutoReconnect(false) ||  // NodeApp retries, with backoff
        !WiFi.setSleepMode(WIFI_NONE_SLEEP)) {                    // every beacon: fresh RSSI
        faults |= rssilink::kFaultWifiMode;
    }
    uint8_t mac[6], actual[6];
    rssilink::node_mac(NODE_ID, mac);
    if (!set_station_mac(mac, actual)) faults |= rssilink::kFaultMacAddress;
    rssilink::coordinator_mac(coordinator_addr);
    on_connected = WiFi.onStationModeConnected(
        [](const WiFiEventStationModeConnected&) { associated = true; });
    on_disconnected = WiFi.onStationModeDisconnected(
        [](const WiFiEventStationModeDisconnected&) { associated = false; });
    faults |= start_espnow();
#if WITH_OTA
    char hostname[16];
    snprintf(hostname, sizeof hostname, "rssi-node-%d", NODE_ID);
    ArduinoOTA.setHostname(hostname);
    ArduinoOTA.setPasswordHash(OTA_PASSWORD_MD5);  // MD5 of RSSI_OTA_PASSWORD, never the password
    ArduinoOTA.begin();
#endif
#if WITH_GYRO
    // Wire.begin() returns nothing to check; GyroHeading checks every transfer
    // (an absent or silent chip shows as the readings' heading fault flag).
    Wire.begin(DEFAULT_GYRO_SDA_PIN, DEFAULT_GYRO_SCL_PIN);
    Wire.setClock(DEFAULT_GYRO_I2C_CLOCK_HZ);
#endif
    app.set_fault(faults);  // the LED double-flashes
    if (faults) {
        // The node's own USB port is free: say which call failed for a bench monitor.
        Serial.begin(DEFAULT_SERIAL_BAUD);
        Serial.printf("\nrssi node %d: setup faults 0x%03x (docs/hardware.md, Status LEDs)\n",
                      NODE_ID, static_cast<unsigned>(faults));
    }
    app.setup();
}

void loop() {
    if (begin_refused) app.set_fault(rssilink::kFaultWifiMode);
    app.loop();
#if WITH_OTA
    ArduinoOTA.handle();
#endif
}
