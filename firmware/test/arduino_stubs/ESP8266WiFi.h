// Declarations only (see Arduino.h in this folder).
#pragma once
#include "Arduino.h"

enum WiFiMode_t { WIFI_OFF = 0, WIFI_STA = 1, WIFI_AP = 2, WIFI_AP_STA = 3 };
enum WiFiSleepType_t { WIFI_NONE_SLEEP = 0, WIFI_LIGHT_SLEEP = 1, WIFI_MODEM_SLEEP = 2 };
enum wl_status_t { WL_IDLE_STATUS = 0, WL_CONNECTED = 3, WL_DISCONNECTED = 6 };
#define WIFI_SCAN_RUNNING (-1)
#define WIFI_SCAN_FAILED (-2)

class ESP8266WiFiClass {
public:
    void persistent(bool persistent);
    bool mode(WiFiMode_t mode);
    bool setAutoReconnect(bool autoReconnect);
    bool setSleepMode(WiFiSleepType_t type, uint8_t listenInterval = 0);
    wl_status_t begin(const char* ssid, const char* passphrase = nullptr, int32_t channel = 0,
                      const uint8_t* bssid = nullptr, bool connect = true);
    bool disconnect(bool wifioff = false);
    wl_status_t status();
    int32_t RSSI();
    int32_t channel();
    int8_t scanNetworks(bool async = false, bool show_hidden = false, uint8_t channel = 0,
                        uint8_t* ssid = nullptr);
    int8_t scanComplete();
    void scanDelete();
    String SSID(uint8_t networkItem);
    int32_t channel(uint8_t networkItem);
    bool softAP(const char* ssid, const char* psk = nullptr, int channel = 1, int ssid_hidden = 0,
                int max_connection = 4, int beacon_interval = 100);
    uint8_t softAPgetStationNum();
};
extern ESP8266WiFiClass WiFi;
