#include "coordinator_app.h"

#include <string.h>

namespace rssilink {

CoordinatorApp::CoordinatorApp(CoordinatorHal& hal, const CoordinatorConfig& config)
    : hal_(hal),
      config_(config),
      status_timer_(config.status_period_ms),
      scan_backoff_(config.scan_retry_base_ms, config.scan_retry_max_ms, 0xC0FFEEu) {
    // STATUS lists the configured nodes, lowest id first, at most kMaxNodes.
    for (uint8_t id = 0; id <= kMaxNodeId && status_.node_count < kMaxNodes; ++id) {
        if (config_.node_id_mask & (1u << id)) status_.nodes[status_.node_count++].node_id = id;
    }
}

void CoordinatorApp::setup() {
    const uint32_t now = hal_.millis();
    channel_ = config_.initial_channel;
    hal_.set_channel(channel_);
    const uint8_t sync = kDelimiter;  // a clean frame boundary for a listening CCU
    queue_frame(&sync, 1);
    send_hello(kHelloBoot, now);
    // Listen on the configured channel first and scan only if no associated
    // node is heard there within rescan_silence_ms: a scan blinds the radio for
    // about 1.5 s, and with the router on its fixed channel it is rarely needed.
    last_associated_ms_ = now;
    status_timer_.start(now + config_.status_period_ms);
}

void CoordinatorApp::loop() {
    const uint32_t now = hal_.millis();
    RxSlot slot;
    while (rx_.pop(&slot)) handle(slot, now);
    status_.ring_overflows = rx_.overflows();
    read_requests(now);
    if (status_timer_.poll(now)) send_status(now);
    follow_channel(now);
    drain_serial();
    show_status(now);
}

void CoordinatorApp::on_radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) {
    RxSlot* slot = rx_.claim();
    if (slot == nullptr) return;  // counted by the ring
    memcpy(slot->mac, mac, 6);
    slot->len = len;
    memcpy(slot->data, data, len < kMaxRadioPayload ? len : kMaxRadioPayload);
    slot->arrival_ms = hal_.millis();
    rx_.commit();
}

int CoordinatorApp::node_index(const uint8_t* mac) const {
    if (memcmp(mac, config_.mac_prefix, 5) != 0) return -1;
    for (uint8_t i = 0; i < status_.node_count; ++i) {
        if (status_.nodes[i].node_id == mac[5]) return i;
    }
    return -1;
}

void CoordinatorApp::handle(const RxSlot& slot, uint32_t now) {
    const int index = node_index(slot.mac);
    NodePacket p;
    if (index < 0 || slot.len > kMaxRadioPayload || !decode_packet(slot.data, slot.len, &p) ||
        p.node_id != slot.mac[5] || p.role != role_for_id(p.node_id)) {
        ++status_.rejected;
        return;
    }
    NodeCounters& counts = status_.nodes[index];
    Track& track = tracks_[index];
    ++counts.received;
    // The same sample again (seq and node clock): a repeat after a lost ack.
    if (track.have_seq && p.seq == track.last_seq && p.node_ms == track.last_node_ms) {
        ++counts.duplicates;
        return;
    }
    if (track.have_seq && !(p.flags & kFlagBoot)) {
        // Forward jumps are losses; a backward step is a reboot whose BOOT frame was lost.
        const uint16_t missing = static_cast<uint16_t>(p.seq - track.last_seq - 1);
        if (missing < 0x8000) counts.missed += missing;
    }
    track.have_seq = true;
    track.last_seq = p.seq;
    track.last_node_ms = p.node_ms;
    if (p.flags & kFlagAssociated) last_associated_ms_ = now;

    const Reading r{p.node_id, p.role, p.seq, p.node_ms, p.rssi_dbm, p.flags, slot.arrival_ms};
    uint8_t frame[kMaxWireFrame];
    const size_t n = encode_frame(r, frame, sizeof frame);
    if (queue_frame(frame, n)) {
        ++counts.forwarded;
        last_forward_ms_ = now;
        forwarded_any_ = true;
    } else {
        ++counts.dropped;
    }
}

// A frame goes into the TX queue whole or not at all, so an overflow never
// leaves half a frame on the wire.
bool CoordinatorApp::queue_frame(const uint8_t* frame, size_t len) {
    if (len == 0 || tx_.free_space() < len) {
        ++status_.serial_overflows;
        return false;
    }
    for (size_t i = 0; i < len; ++i) tx_.push(frame[i]);
    if (len > 1) ++frames_written_;
    return true;
}

void CoordinatorApp::send_hello(uint8_t reason, uint32_t now) {
    Hello h{};
    h.fw_major = kFirmwareMajor;
    h.fw_minor = kFirmwareMinor;
    h.fw_patch = kFirmwarePatch;
    h.protocol_version = kProtocolVersion;
    h.channel = channel_;
    h.reason = reason;
    memcpy(h.mac, config_.mac_prefix, 5);
    h.mac[5] = config_.mac_suffix;
    h.coord_ms = now;
    h.baud = config_.baud;
    uint8_t frame[kMaxWireFrame];
    queue_frame(frame, encode_frame(h, frame, sizeof frame));
}

void CoordinatorApp::send_status(uint32_t now) {
    status_.coord_ms = now;
    status_.channel = channel_;
    uint8_t frame[kMaxWireFrame];
    queue_frame(frame, encode_frame(status_, frame, sizeof frame));
}

// ESP-NOW only reaches nodes on the WAP's channel. Scan when no node has
// reported an association for a while (at boot: the configured channel may be
// wrong; later: the WAP may have moved and taken the nodes along); back off
// while the WAP cannot be found.
void CoordinatorApp::follow_channel(uint32_t now) {
    if (scanning_) {
        const int result = hal_.scan_poll();
        if (result < 0) return;
        scanning_ = false;
        const bool moved = result > 0 && static_cast<uint8_t>(result) != channel_;
        if (result > 0) channel_ = static_cast<uint8_t>(result);
        hal_.set_channel(channel_);  // a scan leaves the radio on whatever channel it ended on
        if (result == 0) {
            next_scan_ms_ = now + scan_backoff_.next_delay();
            return;
        }
        scan_backoff_.reset();
        last_associated_ms_ = now;  // give the nodes time to report on this channel
        if (moved) send_hello(kHelloChannelChange, now);
        return;
    }
    if (reached(now, last_associated_ms_ + config_.rescan_silence_ms) &&
        reached(now, next_scan_ms_)) {
        hal_.scan_start();
        scanning_ = true;
    }
}

void CoordinatorApp::read_requests(uint32_t now) {
    for (int i = 0; i < 64; ++i) {
        const int byte = hal_.serial_read();
        if (byte < 0) return;
        if (requests_.feed(static_cast<uint8_t>(byte)) &&
            requests_.type() == kMsgHelloRequest) {
            send_hello(kHelloRequest, now);
        }
    }
}

void CoordinatorApp::drain_serial() {
    uint8_t chunk[64];
    size_t room = hal_.serial_writable();
    while (room > 0 && tx_.size() > 0) {
        size_t n = 0;
        while (n < sizeof chunk && n < room && tx_.pop(&chunk[n])) ++n;
        const size_t written = hal_.serial_write(chunk, n);
        room = written < room ? room - written : 0;
        if (written < n) break;  // the HAL promised room it did not have; bytes lost
    }
}

// Flicker while readings flow, blink while scanning, off when nothing arrives.
void CoordinatorApp::show_status(uint32_t now) {
    if (scanning_) {
        hal_.led(((now / config_.led_blink_ms) & 1u) != 0);
    } else if (forwarded_any_ && !reached(now, last_forward_ms_ + 1000u)) {
        hal_.led(((now / 32u) & 1u) != 0);
    } else {
        hal_.led(false);
    }
}

}  // namespace rssilink
