// The hardware boundary. The firmware (src/<role>/) implements it over the
// ESP8266 SDK; the software-in-the-loop build (sil/) over a simulated world.
// Nothing here may block: every call returns at once.
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rssilink {

class Clock {
public:
    virtual uint32_t millis() = 0;

protected:
    ~Clock() = default;
};

class NodeHal : public Clock {
public:
    virtual void wifi_begin() = 0;        // start associating with the WAP
    virtual bool wifi_associated() = 0;
    virtual int8_t wifi_rssi() = 0;       // WiFi.RSSI(): dBm, kRssiFailure on failure
    // Queue an ESP-NOW frame to the coordinator; false if the radio refused it.
    virtual bool radio_send(const uint8_t* data, uint8_t len) = 0;
    virtual void led(bool on) = 0;

protected:
    ~NodeHal() = default;
};

class CoordinatorHal : public Clock {
public:
    virtual void scan_start() = 0;        // asynchronous scan for the WAP's SSID
    virtual int scan_poll() = 0;          // -1 running, 0 WAP not found, else its channel
    virtual void set_channel(uint8_t channel) = 0;
    virtual size_t serial_writable() = 0;  // bytes the UART accepts without blocking
    virtual size_t serial_write(const uint8_t* data, size_t len) = 0;
    virtual int serial_read() = 0;        // next received byte, -1 if none
    virtual void led(bool on) = 0;

protected:
    ~CoordinatorHal() = default;
};

}  // namespace rssilink
