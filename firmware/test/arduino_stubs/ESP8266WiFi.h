// Declarations only (see Arduino.h in this folder): libraries/ESP8266WiFi of
// core 3.1.2. The core splits WiFi over ESP8266WiFiGeneric/STA/Scan/AP classes;
// one class here carries the same member declarations.
#pragma once
#include <functional>
#include <memory>

#include "Arduino.h"

// ESP8266WiFiType.h
typedef enum WiFiMode { WIFI_OFF = 0, WIFI_STA = 1, WIFI_AP = 2, WIFI_AP_STA = 3 } WiFiMode_t;
typedef enum WiFiSleepType {
    WIFI_NONE_SLEEP = 0,
    WIFI_LIGHT_SLEEP = 1,
    WIFI_MODEM_SLEEP = 2
} WiFiSleepType_t;
typedef enum {
    WIFI_DISCONNECT_REASON_UNSPECIFIED = 1,
} WiFiDisconnectReason;
struct WiFiEventStationModeConnected {
    String ssid;
    uint8 bssid[6];
    uint8 channel;
};
struct WiFiEventStationModeDisconnected {
    String ssid;
    uint8 bssid[6];
    WiFiDisconnectReason reason;
};
struct WiFiEventHandlerOpaque;
typedef std::shared_ptr<WiFiEventHandlerOpaque> WiFiEventHandler;
struct WiFiState;

// include/wl_definitions.h
typedef enum {
    WL_NO_SHIELD = 255,
    WL_IDLE_STATUS = 0,
    WL_NO_SSID_AVAIL = 1,
    WL_SCAN_COMPLETED = 2,
    WL_CONNECTED = 3,
    WL_CONNECT_FAILED = 4,
    WL_CONNECTION_LOST = 5,
    WL_WRONG_PASSWORD = 6,
    WL_DISCONNECTED = 7
} wl_status_t;

// ESP8266WiFiScan.h
#define WIFI_SCAN_RUNNING (-1)
#define WIFI_SCAN_FAILED (-2)

class ESP8266WiFiClass {
public:
    // ESP8266WiFiGeneric.h
    void persistent(bool persistent);
    bool mode(WiFiMode_t, WiFiState* state = nullptr);
    bool setSleepMode(WiFiSleepType_t type, uint8_t listenInterval = 0);
    int32_t channel(void);
    WiFiEventHandler onStationModeConnected(
        std::function<void(const WiFiEventStationModeConnected&)>);
    WiFiEventHandler onStationModeDisconnected(
        std::function<void(const WiFiEventStationModeDisconnected&)>);
    // ESP8266WiFiSTA.h
    wl_status_t begin(const char* ssid, const char* passphrase = NULL, int32_t channel = 0,
                      const uint8_t* bssid = NULL, bool connect = true);
    bool disconnect(bool wifioff = false);
    bool setAutoReconnect(bool autoReconnect);
    int8_t RSSI();
    // ESP8266WiFiScan.h
    int8_t scanNetworks(bool async = false, bool show_hidden = false, uint8 channel = 0,
                        uint8* ssid = NULL);
    int8_t scanComplete();
    void scanDelete();
    String SSID(uint8_t networkItem);
    int32_t RSSI(uint8_t networkItem);
    uint8_t* BSSID(uint8_t networkItem);
    int32_t channel(uint8_t networkItem);
    // ESP8266WiFiAP.h
    bool softAP(const char* ssid, const char* psk = NULL, int channel = 1, int ssid_hidden = 0,
                int max_connection = 4, int beacon_interval = 100);
    uint8_t softAPgetStationNum();
};
extern ESP8266WiFiClass WiFi;
