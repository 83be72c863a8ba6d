#include "node_app.h"

namespace rssilink {

NodeApp::NodeApp(NodeHal& hal, const NodeConfig& config)
    : hal_(hal),
      config_(config),
      sampler_(config.sample_period_ms),
      backoff_(config.reconnect_base_ms, config.reconnect_max_ms, 0x9E3779B9u * (config.node_id + 1u)) {}

void NodeApp::setup() {
    const uint32_t now = hal_.millis();
    hal_.wifi_begin();
    link_ = Link::kConnecting;
    link_deadline_ = now + config_.connect_timeout_ms;
    sampler_.start(now);  // first sample at once, then every period after it
}

void NodeApp::loop() {
    const uint32_t now = hal_.millis();
    keep_association(now);
    const uint32_t passed = sampler_.poll(now);
    if (passed) sample(now, passed);
    show_status(now);
}

void NodeApp::sample(uint32_t now, uint32_t deadlines_passed) {
    // One seq number per deadline, so a missed deadline shows up as a gap.
    const uint32_t missed = deadlines_passed - 1;
    counters_.samples += deadlines_passed;
    counters_.missed_deadlines += missed;
    seq_ = static_cast<uint16_t>(seq_ + missed);

    const bool associated = hal_.wifi_associated();
    const int8_t rssi = hal_.wifi_rssi();
    uint8_t flags = 0;
    if (associated) flags |= kFlagAssociated;
    if (!associated || rssi == kRssiFailure) flags |= kFlagRssiFailed;
    if (first_sample_) flags |= kFlagBoot;
    if (missed) flags |= kFlagLate;
    const bool valid = !(flags & kFlagRssiFailed);
    if (valid && have_last_rssi_ && rssi != last_rssi_) flags |= kFlagChanged;
    if (valid) {
        last_rssi_ = rssi;
        have_last_rssi_ = true;
    }

    NodePacket packet{config_.node_id, config_.role, seq_, now, rssi, flags};
    uint8_t bytes[kNodePacketSize];
    encode_packet(packet, bytes);
    if (!hal_.radio_send(bytes, sizeof bytes)) ++counters_.send_refused;
    first_sample_ = false;
    seq_ = static_cast<uint16_t>(seq_ + 1);
}

void NodeApp::keep_association(uint32_t now) {
    const bool associated = hal_.wifi_associated();
    switch (link_) {
        case Link::kConnecting:
            if (associated) {
                link_ = Link::kAssociated;
                ++counters_.associations;
                backoff_.reset();
            } else if (reached(now, link_deadline_)) {
                link_ = Link::kWaiting;
                link_deadline_ = now + backoff_.next_delay();
            }
            break;
        case Link::kAssociated:
            if (!associated) {
                ++counters_.disassociations;
                link_ = Link::kWaiting;
                link_deadline_ = now + backoff_.next_delay();
            }
            break;
        case Link::kWaiting:
            if (associated) {  // the SDK found the WAP again on its own
                link_ = Link::kAssociated;
                ++counters_.associations;
                backoff_.reset();
            } else if (reached(now, link_deadline_)) {
                hal_.wifi_begin();
                link_ = Link::kConnecting;
                link_deadline_ = now + config_.connect_timeout_ms;
            }
            break;
    }
}

void NodeApp::on_send_done(bool delivered) {
    last_send_ok_ = delivered;
    if (!delivered) ++counters_.send_failed;
}

// Solid on: associated and the coordinator acknowledges. Off: associated but
// the coordinator does not answer. Blinking: no association.
void NodeApp::show_status(uint32_t now) {
    if (link_ == Link::kAssociated) {
        hal_.led(last_send_ok_);
    } else {
        hal_.led(((now / config_.led_blink_ms) & 1u) != 0);
    }
}

}  // namespace rssilink
