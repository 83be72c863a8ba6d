// The hardware boundary. The firmware (src/<role>/) implements it over the
// ESP8266 SDK; the software-in-the-loop build (sil/hal/) over a simulated world.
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
    // Associated with the WAP (802.11 association, not "has an IP address":
    // RSSI is valid from association on, with or without DHCP).
    virtual bool wifi_associated() = 0;
    virtual int8_t wifi_rssi() = 0;       // WiFi.RSSI(): dBm, kRssiFailure on failure
    // Queue an ESP-NOW frame to the coordinator; false if the radio refused it.
    virtual bool radio_send(const uint8_t* data, uint8_t len) = 0;
    virtual uint32_t random32() = 0;      // hardware random number (session ids)
    virtual void led(bool on) = 0;

protected:
    ~NodeHal() = default;
};

class CoordinatorHal : public Clock {
public:
    virtual bool scan_start() = 0;        // asynchronous scan for the WAP's SSID; false if refused
    // -1 while the scan runs; else how many candidate channels it wrote to
    // `channels` (at most `cap`, best first; 0 = WAP not found).
    virtual int scan_poll(uint8_t* channels, size_t cap) = 0;
    virtual bool set_channel(uint8_t channel) = 0;
    // Queue an ESP-NOW frame to node `node_id`; false if the radio refused it.
    virtual bool radio_send(uint8_t node_id, const uint8_t* data, uint8_t len) = 0;
    virtual void random_bytes(uint8_t* out, size_t len) = 0;  // hardware random (nonces)
    virtual size_t serial_writable() = 0;  // bytes the UART accepts without blocking
    virtual size_t serial_write(const uint8_t* data, size_t len) = 0;
    virtual int serial_read() = 0;        // next received byte, -1 if none
    virtual void led(bool on) = 0;

protected:
    ~CoordinatorHal() = default;
};

}  // namespace rssilink
