// The simulated world of the software-in-the-loop build -- what ArduPilot's
// SITL is to AP_HAL_SITL: a WAP, the radio medium between the boards, each
// board's clock, WiFi station and UART, the faults injected into them, and an
// attacker with a radio. It knows nothing of the firmware apps: boards run
// whatever Firmware is attached to them (sil/hal/ adapts the rssilink apps).
//
// Time advances in 1 ms steps of "true" time (microseconds since the CCU
// opened the port); every board sees it through its own drifting millis().
#pragma once
#include <stdint.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "gyro.h"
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
    struct Flood {
        double from_s, to_s;  // HELLO_REQUESTs back to back at the line's rate
    };
    std::vector<Flood> hello_floods;
    struct Stall {
        double from_s, to_s;  // loop() held up (say, a delay()) while ESP-NOW callbacks still run
    };
    std::vector<Stall> coordinator_stalls;
};

// Someone else's radio on the WAP's channel. spoof: packets from the nodes'
// MACs with every field right (the attacker is assumed to know sessions and
// counters) but no key; also confirms, unknown MACs and version-1 payloads.
// replay: every packet on the air is recorded and played back, some soon
// after, some from long ago (across node reboots); challenges are played back
// to the nodes too.
struct AttackPlan {
    bool spoof = false;
    bool replay = false;
    double rate_hz = 200.0;  // attacker frames per second (each mode)
};

struct WorldConfig {
    uint64_t seed = 1;
    double duration_s = 60.0;
    int wap_channel = 6;
    uint32_t baud = DEFAULT_SERIAL_BAUD;
    uint8_t master_key[rssilink::kMasterKeySize] = {0x51, 0x4c};  // the SIL site's key
    FaultPlan faults;
    AttackPlan attack;
    GyroPlan gyro;  // target nodes in its trace carry a simulated MPU-6050
};

struct RadioCounters {
    uint64_t sent = 0, delivered = 0, lost_random = 0, lost_channel = 0, duplicated = 0;
    uint64_t control_sent = 0, control_delivered = 0, control_lost = 0;  // challenges, answers
};

struct AttackCounters {
    uint64_t spoofed = 0, replayed = 0;
    uint64_t accepted_forgeries = 0;  // READINGs on the serial line no node sent (or sent fewer times)
};

class World;

// What a board runs. The world calls these from its step; the firmware calls
// back into its board (NodeBoard / CoordinatorBoard) for the hardware.
class NodeFirmware {
public:
    virtual ~NodeFirmware() = default;
    virtual void boot() = 0;  // power-on: a fresh firmware instance and setup()
    virtual void loop() = 0;
    virtual void radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) = 0;
    virtual void send_done(bool delivered) = 0;
};

class CoordinatorFirmware {
public:
    virtual ~CoordinatorFirmware() = default;
    virtual void boot() = 0;
    virtual void loop() = 0;
    virtual void radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) = 0;
};

// A node's hardware: clock, WiFi station (association as the SDK does it),
// radio, hardware RNG.
class NodeBoard {
public:
    NodeBoard(World& world, uint8_t node_id, int ppm, uint64_t seed);
    void attach(NodeFirmware* firmware) { firmware_ = firmware; }
    void power_on(int64_t now_us);
    void step(int64_t now_us);
    uint8_t node_id() const { return id_; }
    int radio_channel(int64_t now_us) const;
    bool running() const { return powered_ && booted_; }
    NodeFirmware* firmware() { return firmware_; }

    uint32_t millis() const;
    void wifi_begin();
    bool wifi_associated() const { return associated_; }
    int8_t wifi_rssi() const;
    bool radio_send(const uint8_t* data, uint8_t len);
    uint32_t random32() { return static_cast<uint32_t>(hw_rng_.next()); }
    // The board's I2C gyro, null if it has none.
    SimMpu6050* gyro() { return gyro_.get(); }
    const SimMpu6050* gyro() const { return gyro_.get(); }
    void add_gyro(const GyroPlan& plan, uint64_t seed) { gyro_.reset(new SimMpu6050(plan, id_, seed)); }

private:
    void update_association(int64_t now_us);

    World& world_;
    uint8_t id_;
    int ppm_;
    Rng hw_rng_;
    NodeFirmware* firmware_ = nullptr;
    int64_t boot_us_ = 0;  // when the firmware starts (millis() = 0)
    int64_t now_us_ = 0;
    bool powered_ = false, booted_ = false;
    bool associated_ = false;
    int assoc_channel_ = 0;
    bool connecting_ = false;
    int64_t connect_from_us_ = 0, connect_until_us_ = 0;
    int64_t assoc_delay_us_ = 0, beacon_loss_us_ = 0;
    std::unique_ptr<SimMpu6050> gyro_;
};

// The coordinator's hardware: clock, radio (channel, scans), UART, hardware RNG.
class CoordinatorBoard {
public:
    CoordinatorBoard(World& world, int64_t boot_us, int ppm, std::vector<FaultPlan::Stall> stalls,
                     uint64_t seed);
    void attach(CoordinatorFirmware* firmware) { firmware_ = firmware; }
    void step(int64_t now_us);
    bool listening(int channel) const { return started_ && !scanning_ && channel == channel_; }
    int channel() const { return channel_; }
    void inject_serial(const uint8_t* data, size_t len);
    // What the ESP-NOW receive callback gets (only while listening).
    void radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) {
        if (started_ && firmware_) firmware_->radio_receive(mac, data, len);
    }
    uint32_t scans() const { return scans_; }

    uint32_t millis() const;
    bool scan_start();
    int scan_poll(uint8_t* channels, size_t cap);
    bool set_channel(uint8_t channel);
    bool radio_send(uint8_t node_id, const uint8_t* data, uint8_t len);
    void random_bytes(uint8_t* out, size_t len);
    size_t serial_writable() const { return kUartFifo - fifo_.size(); }
    size_t serial_write(const uint8_t* data, size_t len);
    int serial_read();

private:
    static constexpr size_t kUartFifo = 128;  // the ESP8266 UART TX FIFO

    World& world_;
    CoordinatorFirmware* firmware_ = nullptr;
    int64_t boot_us_;
    int ppm_;
    Rng hw_rng_;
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

class World : public FrameObserver {
public:
    World(const WorldConfig& config, const RssiTrace& trace, SerialLine& line);
    // The boards, for attaching firmware before run().
    std::vector<std::unique_ptr<NodeBoard>>& nodes() { return nodes_; }
    CoordinatorBoard& coordinator() { return *coordinator_; }
    const WorldConfig& config() const { return config_; }
    uint32_t node_mask() const { return node_mask_; }

    // Runs the whole simulation.
    void run();
    // The world's counters as JSON, with the firmware's (a '"key": {...},\n' block) inside.
    std::string summary_json(const std::string& firmware_json) const;

    // For the boards.
    Rng& rng() { return rng_; }
    const RssiTrace& trace() const { return trace_; }
    bool wap_up() const { return wap_up_; }
    int wap_channel() const { return wap_channel_; }
    int64_t wap_changed_us() const { return wap_changed_us_; }
    void send_uplink(NodeBoard& from, const uint8_t* data, uint8_t len, int64_t now_us);
    void send_downlink(uint8_t node_id, const uint8_t* data, uint8_t len, int64_t now_us);
    SerialLine& line() { return line_; }
    uint32_t baud() const { return config_.baud; }

    void on_frame(const std::vector<uint8_t>& clean_frame) override;

private:
    struct InFlight {
        int64_t at_us;
        int channel;
        bool downlink;      // coordinator -> node
        uint8_t node_id;    // sender (uplink) or receiver (downlink)
        int sender;         // index into nodes_ of a genuine uplink sender, -1 otherwise
        uint8_t mac[6];     // the source MAC the frame carries
        uint8_t len;
        uint8_t data[32];
    };
    void apply_faults(int64_t now_us);
    void attack(int64_t now_us);
    void deliver(int64_t now_us);
    void queue(const InFlight& f, Rng& rng, bool reading);
    NodeBoard* board(uint8_t node_id);
    static uint64_t reading_key(uint8_t id, uint16_t seq, uint32_t node_ms, int8_t rssi,
                                uint8_t flags);

    WorldConfig config_;
    const RssiTrace& trace_;
    SerialLine& line_;
    Rng rng_;          // device behaviour: association delays, beacon loss
    Rng radio_rng_;    // the air for readings: loss, duplicates, latency
    Rng control_rng_;  // the air for challenges and answers (so readings draw the same)
    Rng attack_rng_;   // the attacker's choices
    uint32_t node_mask_ = 0;
    std::vector<int64_t> power_on_us_;
    bool wap_up_ = true;
    int wap_channel_;
    int64_t wap_changed_us_ = -1000000000;
    std::vector<std::unique_ptr<NodeBoard>> nodes_;
    std::unique_ptr<CoordinatorBoard> coordinator_;
    std::vector<InFlight> in_flight_;
    RadioCounters radio_;
    uint32_t reboots_done_ = 0, wap_losses_done_ = 0, hello_requests_done_ = 0;
    uint64_t flood_requests_ = 0;
    double flood_bytes_ = 0.0;  // line capacity not used yet (bytes)
    std::vector<bool> reboot_done_, wap_down_done_, wap_up_done_, request_done_;
    // The attacker's recordings, and the readings the nodes really sent.
    std::vector<InFlight> recorded_uplink_, recorded_downlink_;
    std::map<uint64_t, uint32_t> genuine_;  // reading -> times sent, not yet seen on the line
    AttackCounters attack_;
    int64_t next_spoof_us_ = 0, next_replay_us_ = 0;
    int64_t now_us_ = 0;
};
