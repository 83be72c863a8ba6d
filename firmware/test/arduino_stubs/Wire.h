// Declarations only (see Arduino.h): libraries/Wire/Wire.h of the ESP8266
// Arduino core 3.1.2, the calls the node glue makes.
#pragma once
#include <stddef.h>
#include <stdint.h>

class TwoWire {
public:
    void begin(int sda, int scl);
    void setClock(uint32_t);
    void setClockStretchLimit(uint32_t);
    void beginTransmission(uint8_t);
    uint8_t endTransmission(uint8_t);
    size_t requestFrom(uint8_t address, size_t size, bool sendStop);
    size_t write(uint8_t);
    int available(void);
    int read(void);
};
extern TwoWire Wire;
