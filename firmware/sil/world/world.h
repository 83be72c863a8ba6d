// The simulated world of the software-in-the-loop build: a WAP, the radio
// between the nodes and the coordinator, the coordinator's UART and USB bridge,
// and the faults injected into them. Time advances in 1 ms steps of "true"
// time (microseconds since the CCU opened the port); every device sees it
// through its own drifting millis().
#pragma once
#include <stdint.h>

#include <memory>
#include <string>
#include <vector>

#include "rng.h"
#include "rssilink.h"
#include "serial_line.h"
#include "trace.h"

struct FaultPlan {
    double radio_loss = 0.0;     // probability an ESP-NOW frame is lost
    double radio_dup = 0.0;      // probability it arrives twice (lost MAC-level ack)
    double serial_corrupt = 0.0; // probability a serial frame gets one damaged byte
    struct Reboot {
        uint8_t node_id;
        double t_s;
    };
    std::vector<Reboot> reboots;
    struct WapLoss {
        double from_s, to_s;
        int channel_after;  // the WAP's channel when it returns (0 = unchanged)
    };
    std::vector<WapLoss> wap_losses;
    std::vector<double> hello_requests;  // host times the CCU sends HELLO_REQUEST
    struct Stall {
        double from_s, to_s;  // loop() held up (say, a delay()) while ESP-NOW callbacks still run
    };
    std::vector<Stall> coordinator_stalls;
};

struct WorldConfig {
    uint64_t seed = 1;
    double duration_s = 60.0;
    int wap_channel = 6;
    uint32_t baud = DEFAULT_SERIAL_BAUD;
    FaultPlan faults;
};

struct RadioCounters {
    uint64_t sent = 0, delivered = 0, lost_random = 0, lost_channel = 0, duplicated = 0;
};

class World;

// One node: the real NodeApp over a simulated HAL.
class SimNode : public rssilink::NodeHal {
public:
    SimNode(World& world, uint8_t node_id, int ppm);
    void boot(int64_t now_us);
    void power_off() { powered_ = false; }
    void step(int64_t now_us);
    uint8_t node_id() const { return id_; }
    int radio_channel(int64_t now_us) const;
    rssilink::NodeApp* app() { return app_.get(); }
    uint32_t boots() const { return boots_; }

    uint32_t millis() override;
    void wifi_begin() override;
    bool wifi_associated() override { return associated_; }
    int8_t wifi_rssi() override;
    bool radio_send(const uint8_t* data, uint8_t len) override;
    void led(bool) override {}

private:
    void update_association(int64_t now_us);

    World& world_;
    uint8_t id_;
    int64_t boot_us_ = 0;  // when the firmware started (millis() = 0)
    int ppm_;
    int64_t now_us_ = 0;
    bool powered_ = false;
    int64_t power_on_us_ = 0;  // the firmware starts this long after power-on
    bool associated_ = false;
    int assoc_channel_ = 0;
    bool connecting_ = false;
    int64_t connect_from_us_ = 0, connect_until_us_ = 0;
    int64_t assoc_delay_us_ = 0, beacon_loss_us_ = 0;
    uint32_t boots_ = 0;
    std::unique_ptr<rssilink::NodeApp> app_;
};

// The coordinator: the real CoordinatorApp over a simulated HAL with a UART.
class SimCoordinator : public rssilink::CoordinatorHal {
public:
    SimCoordinator(World& world, uint32_t node_mask, int64_t boot_us, int ppm,
                   std::vector<FaultPlan::Stall> stalls);
    void step(int64_t now_us);
    void receive(const uint8_t* mac, const uint8_t* data, uint8_t len);
    bool listening(int channel) const { return started_ && !scanning_ && channel == channel_; }
    void inject_serial(const uint8_t* data, size_t len);
    rssilink::CoordinatorApp& app() { return app_; }
    uint32_t scans() const { return scans_; }

    uint32_t millis() override;
    void scan_start() override;
    int scan_poll() override;
    void set_channel(uint8_t channel) override { channel_ = channel; }
    size_t serial_writable() override { return kUartFifo - fifo_.size(); }
    size_t serial_write(const uint8_t* data, size_t len) override;
    int serial_read() override;
    void led(bool) override {}

private:
    static constexpr size_t kUartFifo = 128;  // the ESP8266 UART TX FIFO
    static rssilink::CoordinatorConfig make_config(uint32_t node_mask, uint32_t baud);

    World& world_;
    rssilink::CoordinatorConfig config_;
    rssilink::CoordinatorApp app_;
    int64_t boot_us_;
    int ppm_;
    int64_t now_us_ = 0;
    bool started_ = false;
    int channel_ = 0;
    bool scanning_ = false;
    int64_t scan_done_us_ = 0;
    uint32_t scans_ = 0;
    std::vector<uint8_t> fifo_;
    std::vector<uint8_t> rx_;
    int64_t line_bits_ = 0;  // bits the line could have sent, not yet used
    std::vector<FaultPlan::Stall> stalls_;
};

class World {
public:
    World(const WorldConfig& config, const RssiTrace& trace, SerialLine& line);
    // Runs the whole simulation; returns the summary as JSON.
    std::string run();

    // For the devices.
    Rng& rng() { return rng_; }
    const RssiTrace& trace() const { return trace_; }
    bool wap_up() const { return wap_up_; }
    int wap_channel() const { return wap_channel_; }
    int64_t wap_changed_us() const { return wap_changed_us_; }
    void radio_send(SimNode& from, const uint8_t* data, uint8_t len, int64_t now_us);
    SerialLine& line() { return line_; }
    uint32_t baud() const { return config_.baud; }

private:
    struct InFlight {
        int64_t at_us;
        int channel;
        uint8_t node_id;
        uint8_t len;
        uint8_t data[16];
    };
    void apply_faults(int64_t now_us);
    void deliver(int64_t now_us);
    std::string summary_json() const;

    WorldConfig config_;
    const RssiTrace& trace_;
    SerialLine& line_;
    Rng rng_;        // device behaviour: association delays, beacon loss
    Rng radio_rng_;  // the air: loss, duplicates, latency
    std::vector<int64_t> power_on_us_;
    bool wap_up_ = true;
    int wap_channel_;
    int64_t wap_changed_us_ = -1000000000;
    std::vector<std::unique_ptr<SimNode>> nodes_;
    std::unique_ptr<SimCoordinator> coordinator_;
    std::vector<InFlight> in_flight_;
    RadioCounters radio_;
    uint32_t reboots_done_ = 0, wap_losses_done_ = 0, hello_requests_done_ = 0;
    std::vector<bool> reboot_done_, wap_down_done_, wap_up_done_, request_done_;
};
