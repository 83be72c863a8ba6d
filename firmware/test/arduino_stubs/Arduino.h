// Declarations only: the few ESP8266 Arduino core calls the firmware glue
// (firmware/src) uses, with the core's signatures, so `make -C firmware test`
// can type-check the glue on the host. Nothing here is linked or run.
#pragma once
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define HIGH 1
#define LOW 0
#define OUTPUT 1
typedef uint8_t uint8;
typedef uint8_t u8;
typedef uint16_t uint16;
typedef uint32_t uint32;

unsigned long millis();
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);

class String {
public:
    bool operator==(const char* other) const;
};

class HardwareSerial {
public:
    void begin(unsigned long baud);
    void setDebugOutput(bool on);
    int availableForWrite();
    size_t write(const uint8_t* data, size_t len);
    int read();
    size_t printf(const char* format, ...);
};
extern HardwareSerial Serial;

class EspClass {
public:
    void restart();
};
extern EspClass ESP;
