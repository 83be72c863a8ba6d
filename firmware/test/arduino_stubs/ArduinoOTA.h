// Declarations only: libraries/ArduinoOTA/ArduinoOTA.h of core 3.1.2.
#pragma once
#include "ESP8266WiFi.h"

class ArduinoOTAClass {
public:
    void setHostname(const char* hostname);
    // The password as MD5(password) in hex: the image holds no plaintext.
    void setPasswordHash(const char* password);
    void begin(bool useMDNS = true);
    void handle();
};
extern ArduinoOTAClass ArduinoOTA;
