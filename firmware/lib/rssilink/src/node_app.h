// The node firmware's logic (both roles): sample WiFi.RSSI() on a drift-free
// schedule, send each sample to the coordinator, keep the WAP association
// alive with backoff, drive the status LED. Never blocks.
#pragma once
#include <stdint.h>

#include "defaults.h"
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
};

struct NodeCountersLocal {
    uint32_t samples;         // deadlines served
    uint32_t missed_deadlines;
    uint32_t send_refused;    // radio_send() returned false
    uint32_t send_failed;     // the coordinator did not acknowledge
    uint32_t associations;
    uint32_t disassociations;
};

class NodeApp {
public:
    NodeApp(NodeHal& hal, const NodeConfig& config);

    void setup();
    void loop();
    // From the ESP-NOW send callback: whether the coordinator acknowledged.
    void on_send_done(bool delivered);

    enum class Link : uint8_t { kConnecting, kAssociated, kWaiting };
    Link link() const { return link_; }
    const NodeCountersLocal& counters() const { return counters_; }

private:
    void sample(uint32_t now, uint32_t deadlines_passed);
    void keep_association(uint32_t now);
    void show_status(uint32_t now);

    NodeHal& hal_;
    NodeConfig config_;
    PeriodicDeadline sampler_;
    Backoff backoff_;
    Link link_ = Link::kConnecting;
    uint32_t link_deadline_ = 0;  // connect timeout or next retry, by state
    uint16_t seq_ = 0;
    bool first_sample_ = true;
    int8_t last_rssi_ = 0;
    bool have_last_rssi_ = false;
    bool last_send_ok_ = true;
    NodeCountersLocal counters_{};
};

}  // namespace rssilink
