#include "coordinator_app.h"

#include <string.h>

#include "led_pattern.h"

namespace rssilink {

CoordinatorApp::CoordinatorApp(CoordinatorHal& hal, const CoordinatorConfig& config)
    : hal_(hal),
      config_(config),
      status_timer_(config.status_period_ms),
      scan_backoff_(config.scan_retry_base_ms, config.scan_retry_max_ms, 0xC0FFEEu) {
    memset(index_by_id_, -1, sizeof index_by_id_);
    // STATUS lists the configured nodes, lowest id first, at most kMaxNodes.
    for (uint8_t id = 0; id <= kMaxNodeId && status_.node_count < kMaxNodes; ++id) {
        if (!(config_.node_id_mask & (1u << id))) continue;
        const uint8_t index = status_.node_count++;
        status_.nodes[index].node_id = id;
        index_by_id_[id] = static_cast<int8_t>(index);
        uint8_t key[kNodeKeySize];
        derive_node_key(config_.master_key, id, key);
        keys_[index].set(key, sizeof key);
        memset(key, 0, sizeof key);
    }
    memset(config_.master_key, 0, sizeof config_.master_key);  // the derived keys suffice
    coordinator_mac(station_mac_);
}

void CoordinatorApp::set_station_mac(const uint8_t mac[6]) { memcpy(station_mac_, mac, 6); }

void CoordinatorApp::setup() {
    const uint32_t now = hal_.millis();
    tune(config_.initial_channel);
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
    service_handshakes(now);
    refresh_counters();
    read_requests(now);
    if (hello_owed_ && reached(now, last_hello_answer_ms_ + config_.hello_min_interval_ms)) {
        hello_owed_ = false;
        last_hello_answer_ms_ = now;
        send_hello(kHelloRequest, now);
    }
    if (status_timer_.poll(now)) send_status(now);
    follow_channel(now);
    drain_serial();
    show_status(now);
}

// SDK context: a few compares and a copy. Frames from MACs outside the
// allow-list and of impossible sizes never take a ring slot, so they cannot
// crowd out the nodes' frames; whether a frame is authentic is decided in loop().
void CoordinatorApp::on_radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len) {
    const int id = node_id_of_mac(mac);
    const int index = id < 0 ? -1 : index_by_id_[id];
    if (index < 0) {
        cb_unknown_mac_ = cb_unknown_mac_ + 1;
        return;
    }
    // 28: a reading; 32: a challenge's answer or a reading with heading (link version 3).
    static_assert(kHeadingReadingPacketSize == kConfirmPacketSize, "one size check for both");
    if (len != kReadingPacketSize && len != kConfirmPacketSize) {
        cb_malformed_ = cb_malformed_ + 1;
        return;
    }
    RxSlot* slot = rx_.claim();
    if (slot == nullptr) return;  // counted by the ring
    slot->node_index = static_cast<uint8_t>(index);
    slot->len = len;
    memcpy(slot->data, data, len);
    slot->arrival_ms = hal_.millis();
    rx_.commit();
}

void CoordinatorApp::handle(const RxSlot& slot, uint32_t now) {
    switch (packet_kind(slot.data, slot.len)) {
        case kPacketReading: handle_reading(slot.node_index, slot, now); break;
        case kPacketConfirm: handle_confirm(slot.node_index, slot, now); break;
        default: ++malformed_; break;
    }
}

void CoordinatorApp::handle_reading(int index, const RxSlot& slot, uint32_t now) {
    const uint8_t id = status_.nodes[index].node_id;
    NodePacket p;
    if (!decode_packet(slot.data, slot.len, &p) || p.node_id != id ||
        p.role != role_for_id(id)) {
        ++malformed_;
        return;
    }
    if (!verify(keys_[index], slot.data, slot.len)) {
        ++health_.bad_tag;
        return;
    }
    const Track& t = tracks_[index];
    if (t.confirmed && p.session == t.session) {
        accept(index, p, slot.arrival_ms, now);
    } else if (t.have_retired && p.session == t.retired_session) {
        ++health_.replayed;  // a boot the node has left: no need to ask again
    } else {
        hold(index, p, slot.arrival_ms, now);  // a reboot, or a recording of an old boot
    }
}

// An authentic reading of the node's confirmed session: forward it if its
// counter is above the last one accepted.
void CoordinatorApp::accept(int index, const NodePacket& p, uint32_t arrival_ms, uint32_t now) {
    NodeCounters& counts = status_.nodes[index];
    Track& t = tracks_[index];
    if (t.have_counter && p.counter == t.last_counter) {
        ++counts.received;
        ++counts.duplicates;  // a MAC-level retransmission after a lost ack
        return;
    }
    if (t.have_counter && p.counter < t.last_counter) {
        ++health_.replayed;
        return;
    }
    // New to us, but taken too long ago by the node's own clock: a recording
    // of a reading we never heard, or one held back and relayed.
    if (t.have_anchor && static_cast<int32_t>((arrival_ms - p.node_ms) - t.anchor) >
                             static_cast<int32_t>(config_.max_reading_delay_ms)) {
        ++health_.stale;
        return;
    }
    t.have_counter = true;
    t.last_counter = p.counter;
    ++counts.received;
    if (t.have_seq && !(p.flags & kFlagBoot)) {
        // Within a session seq only moves forward (counters rule out replays);
        // a forward jump counts the numbers in between as losses.
        const uint16_t missing = static_cast<uint16_t>(p.seq - t.last_seq - 1);
        if (missing < 0x8000) counts.missed += missing;
    }
    t.have_seq = true;
    t.last_seq = p.seq;
    if (p.flags & kFlagAssociated) last_associated_ms_ = now;

    const Reading r{p.node_id, p.role, p.seq, p.node_ms, p.rssi_dbm, p.flags, arrival_ms};
    uint8_t frame[kMaxWireFrame];
    const size_t n = encode_frame(r, frame, sizeof frame);
    if (queue_frame(frame, n)) {
        ++counts.forwarded;
        last_forward_ms_ = now;
        forwarded_any_ = true;
        // The heading goes in a frame of its own right after the READING: a CCU
        // that predates it skips it as an unknown type and keeps the reading.
        if (p.has_heading) {
            const Heading h{p.node_id, p.seq, p.node_ms, p.heading_cdeg, p.heading_flags,
                            arrival_ms};
            queue_frame(frame, encode_frame(h, frame, sizeof frame));  // full: counted there
        }
    } else {
        ++counts.dropped;
    }
}

// A reading of a session the coordinator has not confirmed: keep it (a node
// that just booted loses nothing) and ask the node which session it is in.
void CoordinatorApp::hold(int index, const NodePacket& p, uint32_t arrival_ms, uint32_t now) {
    Track& t = tracks_[index];
    if (t.pending_count == kPendingSlots) {
        memmove(t.pending, t.pending + 1, (kPendingSlots - 1) * sizeof t.pending[0]);
        --t.pending_count;
        ++health_.unconfirmed_dropped;
    }
    t.pending[t.pending_count++] = Pending{p, arrival_ms};
    if (!t.challenge_open || reached(now, t.challenge_ms + config_.challenge_retry_ms)) {
        send_challenge(index, now);
    }
}

void CoordinatorApp::send_challenge(int index, uint32_t now) {
    Track& t = tracks_[index];
    Challenge c{status_.nodes[index].node_id, {}};
    hal_.random_bytes(c.nonce, kNonceSize);  // fresh per challenge: old answers never fit
    memcpy(t.nonce, c.nonce, kNonceSize);
    t.challenge_open = true;
    t.challenge_ms = now;
    uint8_t bytes[kChallengePacketSize];
    const size_t n = encode_packet(c, keys_[index], bytes);
    // A refused send is retried with a fresh nonce after challenge_retry_ms.
    hal_.radio_send(c.node_id, bytes, static_cast<uint8_t>(n));
    ++health_.challenges_sent;
}

// The node's answer names its current session, bound to our fresh nonce: only
// the node itself, now, can have made it. Held readings of that session are
// forwarded in counter order; held readings of any other session are replays.
void CoordinatorApp::handle_confirm(int index, const RxSlot& slot, uint32_t now) {
    Confirm c;
    if (!decode_packet(slot.data, slot.len, &c) || c.node_id != status_.nodes[index].node_id) {
        ++malformed_;
        return;
    }
    if (!verify(keys_[index], slot.data, slot.len)) {
        ++health_.bad_tag;
        return;
    }
    Track& t = tracks_[index];
    if (!t.challenge_open || memcmp(c.nonce, t.nonce, kNonceSize) != 0) {
        // A retransmission of the answer just accepted is benign; once a new
        // challenge is open, an old answer can only be a replay.
        const bool duplicate = !t.challenge_open && t.have_last_nonce &&
                               memcmp(c.nonce, t.last_nonce, kNonceSize) == 0;
        if (!duplicate) ++health_.replayed;  // an answer to a challenge that is no longer open
        return;
    }
    t.challenge_open = false;
    t.have_last_nonce = true;
    memcpy(t.last_nonce, c.nonce, kNonceSize);
    ++health_.confirms_accepted;
    // The answer is as fresh as our nonce: its node_ms anchors the node's
    // clock to ours, and every reading is judged against it (stale).
    t.have_anchor = true;
    t.anchor = slot.arrival_ms - c.node_ms;
    t.anchor_due_ms = now + config_.reanchor_ms;
    if (!t.confirmed || t.session != c.session) {  // a reboot (or our own boot): start afresh
        if (t.confirmed) {
            t.have_retired = true;
            t.retired_session = t.session;
        }
        t.confirmed = true;
        t.session = c.session;
        t.have_counter = false;
        t.have_seq = false;
    }
    // Insertion sort: at most kPendingSlots entries.
    for (uint8_t i = 1; i < t.pending_count; ++i) {
        const Pending x = t.pending[i];
        uint8_t j = i;
        for (; j > 0 && t.pending[j - 1].packet.counter > x.packet.counter; --j) {
            t.pending[j] = t.pending[j - 1];
        }
        t.pending[j] = x;
    }
    for (uint8_t i = 0; i < t.pending_count; ++i) {
        if (t.pending[i].packet.session == t.session) {
            accept(index, t.pending[i].packet, t.pending[i].arrival_ms, now);
        } else {
            ++health_.replayed;  // authentic, but of a boot the node is not in
            t.have_retired = true;
            t.retired_session = t.pending[i].packet.session;
        }
    }
    t.pending_count = 0;
}

// Held readings expire; an unanswered challenge is repeated with a fresh nonce.
void CoordinatorApp::service_handshakes(uint32_t now) {
    for (uint8_t i = 0; i < status_.node_count; ++i) {
        Track& t = tracks_[i];
        uint8_t expired = 0;
        while (expired < t.pending_count &&
               reached(now, t.pending[expired].arrival_ms + config_.pending_max_age_ms)) {
            ++expired;
        }
        if (expired) {
            memmove(t.pending, t.pending + expired, (t.pending_count - expired) * sizeof t.pending[0]);
            t.pending_count = static_cast<uint8_t>(t.pending_count - expired);
            health_.unconfirmed_dropped += expired;
        }
        if (t.pending_count > 0 && t.challenge_open &&
            reached(now, t.challenge_ms + config_.challenge_retry_ms)) {
            send_challenge(i, now);
        } else if (t.confirmed && reached(now, t.anchor_due_ms)) {
            t.anchor_due_ms = now + config_.reanchor_ms;  // a node that is off: once per interval
            send_challenge(i, now);
        }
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
    memcpy(h.mac, station_mac_, 6);
    h.coord_ms = now;
    h.baud = config_.baud;
    uint8_t frame[kMaxWireFrame];
    queue_frame(frame, encode_frame(h, frame, sizeof frame));
}

// STATUS every period; HEALTH right after it once anything was refused or an
// SDK call failed (so a CCU that predates HEALTH sees no new frames while all
// is well; its decoder counts HEALTH as unknown_type and moves on).
void CoordinatorApp::refresh_counters() {
    status_.ring_overflows = rx_.overflows();
    health_.unknown_mac = cb_unknown_mac_;
    health_.malformed = cb_malformed_ + malformed_;
    health_.faults = faults_;
    status_.rejected = health_.unknown_mac + health_.malformed + health_.bad_tag +
                       health_.replayed + health_.stale;
}

void CoordinatorApp::send_status(uint32_t now) {
    refresh_counters();
    status_.coord_ms = now;
    status_.channel = channel_;
    uint8_t frame[kMaxWireFrame];
    queue_frame(frame, encode_frame(status_, frame, sizeof frame));
    Health h = health_;
    h.coord_ms = now;
    if (h.faults || h.unknown_mac || h.malformed || h.bad_tag || h.replayed || h.stale ||
        h.unconfirmed_dropped || h.hello_requests_deferred) {
        queue_frame(frame, encode_frame(h, frame, sizeof frame));
    }
}

void CoordinatorApp::tune(uint8_t channel) {
    channel_ = channel;
    if (!hal_.set_channel(channel)) faults_ |= kFaultChannel;
}

// ESP-NOW only reaches nodes on the WAP's channel. When no node has reported
// an association for a while (at boot: the configured channel may be wrong;
// later: the WAP may have moved and taken the nodes along), try the next
// channel the last scan found the SSID on (several BSSIDs may carry it: the
// nodes are on the one they joined, not necessarily the strongest here), and
// scan again, with backoff, once every candidate was tried.
void CoordinatorApp::follow_channel(uint32_t now) {
    if (scanning_) {
        const int found = hal_.scan_poll(candidates_, kScanCandidates);
        if (found < 0) return;
        scanning_ = false;
        if (found == 0) {
            tune(channel_);  // a scan leaves the radio on whatever channel it ended on
            next_scan_ms_ = now + scan_backoff_.next_delay();
            return;
        }
        candidate_count_ = static_cast<uint8_t>(found);
        candidate_next_ = 0;
        scan_backoff_.reset();
    } else if (!reached(now, last_associated_ms_ + config_.rescan_silence_ms)) {
        return;
    }
    if (candidate_next_ < candidate_count_) {
        const uint8_t next = candidates_[candidate_next_++];
        const bool moved = next != channel_;
        tune(next);
        last_associated_ms_ = now;  // give the nodes time to report on this channel
        if (moved) send_hello(kHelloChannelChange, now);
        return;
    }
    if (reached(now, next_scan_ms_)) {
        if (hal_.scan_start()) {
            scanning_ = true;
            candidate_count_ = candidate_next_ = 0;
        } else {
            faults_ |= kFaultScan;
            next_scan_ms_ = now + scan_backoff_.next_delay();
        }
    }
}

// HELLO_REQUESTs are answered at once, but at most once per
// hello_min_interval_ms: requests in between owe one more HELLO at the end of
// the interval, however many there were, so a flood costs the line one HELLO
// per interval and never crowds out readings.
void CoordinatorApp::read_requests(uint32_t now) {
    for (int i = 0; i < 64; ++i) {
        const int byte = hal_.serial_read();
        if (byte < 0) return;
        if (!requests_.feed(static_cast<uint8_t>(byte)) || requests_.type() != kMsgHelloRequest)
            continue;
        if (!hello_answered_ ||
            reached(now, last_hello_answer_ms_ + config_.hello_min_interval_ms)) {
            hello_answered_ = true;
            last_hello_answer_ms_ = now;
            send_hello(kHelloRequest, now);
        } else {
            hello_owed_ = true;
            ++health_.hello_requests_deferred;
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

// Two short flashes a second: an SDK call failed (HEALTH.faults says which).
// Otherwise flicker while readings flow, blink while scanning, off when
// nothing arrives.
void CoordinatorApp::show_status(uint32_t now) {
    if (faults_) {
        hal_.led(fault_pattern(now));
    } else if (scanning_) {
        hal_.led(((now / config_.led_blink_ms) & 1u) != 0);
    } else if (forwarded_any_ && !reached(now, last_forward_ms_ + 1000u)) {
        hal_.led(((now / 32u) & 1u) != 0);
    } else {
        hal_.led(false);
    }
}

}  // namespace rssilink
