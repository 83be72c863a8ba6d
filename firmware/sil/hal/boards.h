// The SIL's HAL adapters (what AP_HAL_SITL is to ArduPilot's SITL): the real
// NodeApp / CoordinatorApp over rssilink's hal.h, each call answered by its
// board in the simulated world (sil/world). The world never sees the apps.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "rssilink.h"
#include "world.h"

// The node's I2C bus: the board's simulated gyro answers it (no gyro: nothing does).
class SilI2c : public rssilink::I2cBus {
public:
    explicit SilI2c(NodeBoard& board) : board_(board) {}
    bool write_register(uint8_t address, uint8_t reg, uint8_t value) override {
        return board_.gyro() && board_.gyro()->write_register(address, reg, value);
    }
    bool read_registers(uint8_t address, uint8_t reg, uint8_t* out, size_t len) override {
        return board_.gyro() && board_.gyro()->read_registers(address, reg, out, len);
    }

private:
    NodeBoard& board_;
};

class SilNode : public NodeFirmware, public rssilink::NodeHal {
public:
    SilNode(NodeBoard& board, const uint8_t master_key[rssilink::kMasterKeySize]);

    // NodeFirmware: what the board's power and radio do to the firmware.
    void boot() override;  // a power cycle: a new NodeApp, as after a real reset
    void loop() override { app_->loop(); }
    void radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) override {
        app_->on_radio_receive(mac, data, len);
    }
    void send_done(bool delivered) override { app_->on_send_done(delivered); }

    // NodeHal
    uint32_t millis() override { return board_.millis(); }
    void wifi_begin() override { board_.wifi_begin(); }
    bool wifi_associated() override { return board_.wifi_associated(); }
    int8_t wifi_rssi() override { return board_.wifi_rssi(); }
    bool radio_send(const uint8_t* data, uint8_t len) override { return board_.radio_send(data, len); }
    uint32_t random32() override { return board_.random32(); }
    void led(bool) override {}

    const rssilink::NodeApp* app() const { return app_.get(); }
    const rssilink::GyroHeading* gyro() const { return gyro_.get(); }
    uint8_t node_id() const { return board_.node_id(); }

private:
    NodeBoard& board_;
    rssilink::NodeConfig config_;
    SilI2c i2c_;
    // A board with a gyro runs the WITH_GYRO firmware: a fresh GyroHeading per boot.
    std::unique_ptr<rssilink::GyroHeading> gyro_;
    std::unique_ptr<rssilink::NodeApp> app_;
};

class SilCoordinator : public CoordinatorFirmware, public rssilink::CoordinatorHal {
public:
    SilCoordinator(CoordinatorBoard& board, uint32_t node_mask, uint32_t baud,
                   const uint8_t master_key[rssilink::kMasterKeySize]);

    void boot() override;
    void loop() override { app_->loop(); }
    void radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) override {
        app_->on_radio_receive(mac, data, len);  // what the ESP-NOW callback does
    }

    // CoordinatorHal
    uint32_t millis() override { return board_.millis(); }
    bool scan_start() override { return board_.scan_start(); }
    int scan_poll(uint8_t* channels, size_t cap) override { return board_.scan_poll(channels, cap); }
    bool set_channel(uint8_t channel) override { return board_.set_channel(channel); }
    bool radio_send(uint8_t node_id, const uint8_t* data, uint8_t len) override {
        return board_.radio_send(node_id, data, len);
    }
    void random_bytes(uint8_t* out, size_t len) override { board_.random_bytes(out, len); }
    size_t serial_writable() override { return board_.serial_writable(); }
    size_t serial_write(const uint8_t* data, size_t len) override {
        return board_.serial_write(data, len);
    }
    int serial_read() override { return board_.serial_read(); }
    void led(bool) override {}

    const rssilink::CoordinatorApp* app() const { return app_.get(); }

private:
    CoordinatorBoard& board_;
    rssilink::CoordinatorConfig config_;
    std::unique_ptr<rssilink::CoordinatorApp> app_;
};

// The firmware's counters for the run summary: "nodes_last_boot" and "coordinator".
std::string firmware_summary_json(const std::vector<std::unique_ptr<SilNode>>& nodes,
                                  const SilCoordinator& coordinator, uint32_t scans);
