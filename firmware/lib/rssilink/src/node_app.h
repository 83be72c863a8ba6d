// The node firmware's logic (both roles): sample WiFi.RSSI() on a drift-free
// schedule, send each sample to the coordinator as an authenticated packet,
// answer the coordinator's session challenges, keep the WAP association alive
// with backoff, drive the status LED. Never blocks.
#pragma once
#include <stdint.h>

#include "auth.h"
#include "defaults.h"
#include "gyro_heading.h"
#include "hal.h"
#include "messages.h"
#include "schedule.h"

namespace rssilink {

struct NodeConfig {
    uint8_t node_id;
    uint8_t role;
    uint32_t sample_period_ms = DEFAULT_SAMPLE_PERIOD_MS;
    uint32_t connect_timeout_ms = DEFAULT_CONNECT_TIMEOUT_MS;
    uint32_t reconnect_base_ms = DEFAULT_RECONNECT_BASE_MS;
    uint32_t reconnect_max_ms = DEFAULT_RECONNECT_MAX_MS;
    uint32_t led_blink_ms = DEFAULT_LED_BLINK_MS;
    uint32_t confirm_min_interval_ms = DEFAULT_CONFIRM_MIN_INTERVAL_MS;
    uint8_t node_key[kNodeKeySize] = {};  // derive_node_key(master, node_id)
};

struct NodeCountersLocal {
    uint32_t samples;         // deadlines served
    uint32_t missed_deadlines;
    uint32_t send_refused;    // radio_send() returned false
    uint32_t send_failed;     // the coordinator did not acknowledge
    uint32_t associations;
    uint32_t disassociations;
    uint32_t challenges_answered;
    uint32_t challenges_refused;  // bad tag or layout, another node's, repeated, too soon
    uint32_t rx_busy;             // a packet arrived while the previous one was unread
};

class NodeApp {
public:
    // `gyro`: a target node's heading source (WITH_GYRO builds); its heading goes
    // with every reading (link version 3). Null: readings as link version 2.
    NodeApp(NodeHal& hal, const NodeConfig& config, GyroHeading* gyro = nullptr);

    void setup();
    void loop();
    // From the ESP-NOW send callback: whether the coordinator acknowledged.
    void on_send_done(bool delivered);
    // ESP-NOW receive callback body: copy into the one-packet mailbox and return.
    void on_radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len);
    // An SDK call of the glue failed (FaultBit): the LED shows the fault pattern.
    void set_fault(uint32_t fault_bits) { faults_ |= fault_bits; }

    enum class Link : uint8_t { kConnecting, kAssociated, kWaiting };
    Link link() const { return link_; }
    const NodeCountersLocal& counters() const { return counters_; }
    uint32_t session() const { return session_; }
    uint32_t faults() const { return faults_; }

private:
    void sample(uint32_t now, uint32_t deadlines_passed);
    void answer_challenge(uint32_t now);
    void keep_association(uint32_t now);
    void show_status(uint32_t now);

    NodeHal& hal_;
    GyroHeading* gyro_;
    NodeConfig config_;
    HmacSha256Key key_;
    PeriodicDeadline sampler_;
    Backoff backoff_;
    Link link_ = Link::kConnecting;
    uint32_t link_deadline_ = 0;  // connect timeout or next retry, by state
    uint16_t seq_ = 0;
    uint32_t session_ = 0;
    uint32_t counter_ = 0;        // the next reading's counter
    bool first_sample_ = true;
    int8_t last_rssi_ = 0;
    bool have_last_rssi_ = false;
    bool last_send_ok_ = true;
    uint32_t faults_ = 0;
    // Mailbox between the receive callback (fills it, then sets full) and loop().
    uint8_t rx_[kMaxPacketSize];
    volatile uint8_t rx_len_ = 0;
    volatile bool rx_full_ = false;
    bool answered_any_ = false;
    uint32_t last_answer_ms_ = 0;
    uint8_t last_nonce_[kNonceSize] = {};
    NodeCountersLocal counters_{};
};

}  // namespace rssilink
