// Declarations only.
#pragma once
class ArduinoOTAClass {
public:
    void setHostname(const char* hostname);
    void setPassword(const char* password);
    void begin(bool useMDNS = true);
    void handle();
};
extern ArduinoOTAClass ArduinoOTA;
