#include "node_app.h"

#include <string.h>

#include "addressing.h"
#include "led_pattern.h"

namespace rssilink {

NodeApp::NodeApp(NodeHal& hal, const NodeConfig& config, GyroHeading* gyro)
    : hal_(hal),
      gyro_(gyro),
      config_(config),
      key_(config.node_key, kNodeKeySize),
      sampler_(config.sample_period_ms),
      backoff_(config.reconnect_base_ms, config.reconnect_max_ms, 0x9E3779B9u * (config.node_id + 1u)) {
    memset(config_.node_key, 0, sizeof config_.node_key);  // only the prepared key stays
}

void NodeApp::setup() {
    const uint32_t now = hal_.millis();
    // A fresh session per boot: the coordinator can tell this boot's packets
    // from recordings of an earlier one, and asks the node (challenge) before
    // it trusts a session it has not seen.
    session_ = hal_.random32();
    counter_ = 0;
    hal_.wifi_begin();
    link_ = Link::kConnecting;
    link_deadline_ = now + config_.connect_timeout_ms;
    sampler_.start(now);  // first sample at once, then every period after it
    if (gyro_) gyro_->setup(now);
}

void NodeApp::loop() {
    const uint32_t now = hal_.millis();
    if (rx_full_) answer_challenge(now);
    keep_association(now);
    if (gyro_) gyro_->poll(now);  // before sampling: the reading gets the newest heading
    const uint32_t passed = sampler_.poll(now);
    if (passed) sample(now, passed);
    show_status(now);
}

void NodeApp::on_radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) {
    // Only the coordinator talks to nodes; everything else is dropped here,
    // unread, and costs the loop nothing.
    if (!is_coordinator_mac(mac) || len != kChallengePacketSize) return;
    if (rx_full_) {
        ++counters_.rx_busy;
        return;
    }
    memcpy(rx_, data, len);
    rx_len_ = len;
    rx_full_ = true;
}

void NodeApp::answer_challenge(uint32_t now) {
    Challenge c{};
    const bool valid = decode_packet(rx_, rx_len_, &c) && c.node_id == config_.node_id &&
                       verify(key_, rx_, rx_len_);
    // A repeat of the nonce just answered (a duplicate, or a replay) and
    // anything sooner than the minimum interval get no answer.
    const bool repeated = answered_any_ && memcmp(c.nonce, last_nonce_, kNonceSize) == 0;
    const bool too_soon = answered_any_ && !reached(now, last_answer_ms_ + config_.confirm_min_interval_ms);
    rx_full_ = false;
    if (!valid || repeated || too_soon) {
        ++counters_.challenges_refused;
        return;
    }
    Confirm answer{config_.node_id, session_, counter_, now, {}};
    memcpy(answer.nonce, c.nonce, kNonceSize);
    uint8_t bytes[kConfirmPacketSize];
    const size_t n = encode_packet(answer, key_, bytes);
    if (!hal_.radio_send(bytes, static_cast<uint8_t>(n))) ++counters_.send_refused;
    memcpy(last_nonce_, c.nonce, kNonceSize);
    answered_any_ = true;
    last_answer_ms_ = now;
    ++counters_.challenges_answered;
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

    NodePacket packet{config_.node_id, config_.role, seq_, now, rssi, flags, session_,
                      counter_};
    if (gyro_) {
        const HeadingSample h = gyro_->take();
        packet.has_heading = true;
        packet.heading_cdeg = h.heading_cdeg;
        packet.heading_flags = h.flags;
    }
    uint8_t bytes[kMaxPacketSize];
    const size_t n = encode_packet(packet, key_, bytes);
    if (!hal_.radio_send(bytes, static_cast<uint8_t>(n))) ++counters_.send_refused;
    ++counter_;  // also when refused: a counter value is never used twice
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
// the coordinator does not answer. Blinking: no association. Two short flashes
// a second: an SDK call failed at setup (the board needs attention, not time).
void NodeApp::show_status(uint32_t now) {
    if (faults_) {
        hal_.led(fault_pattern(now));
    } else if (link_ == Link::kAssociated) {
        hal_.led(last_send_ok_);
    } else {
        hal_.led(((now / config_.led_blink_ms) & 1u) != 0);
    }
}

}  // namespace rssilink
