// Declarations only: the ESP8266 Arduino core 3.1.2 calls the firmware glue
// (firmware/src) uses, declared as the core's headers declare them (the header
// is named above each group), so `make -C firmware test` type-checks the glue
// on the host. Nothing here is linked or run.
#pragma once
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

// tools/sdk/include/c_types.h
typedef unsigned char uint8;
typedef uint8_t u8;
typedef unsigned short uint16;
typedef unsigned int uint32;
typedef signed char sint8;

// cores/esp8266/Arduino.h, core_esp8266_wiring_digital.cpp
#define HIGH 0x1
#define LOW 0x0
#define OUTPUT 0x01
unsigned long millis(void);
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t val);

// cores/esp8266/WString.h
class String {
public:
    bool operator==(const char* cstr) const;
};

// cores/esp8266/HardwareSerial.h (Print::printf in Print.h)
class HardwareSerial {
public:
    void begin(unsigned long baud);
    void setDebugOutput(bool);
    int availableForWrite(void);
    size_t write(const uint8_t* buffer, size_t size);
    int read(void);
    size_t printf(const char* format, ...) __attribute__((format(printf, 2, 3)));
};
extern HardwareSerial Serial;

// cores/esp8266/Esp.h
class EspClass {
public:
    void restart();
    uint8_t* random(uint8_t* resultArray, const size_t outputSizeBytes) const;
    uint32_t random() const;
};
extern EspClass ESP;
