// The coordinator firmware's logic: take authenticated ESP-NOW packets from
// the configured nodes, refuse forgeries and replays, stamp their arrival,
// forward them as READING frames over serial, send STATUS every second (and
// HEALTH after it when something was refused or failed), HELLO at boot / on
// request (rate limited) / on a channel change, and follow the WAP's channel.
// The radio callback only filters by MAC and copies into a ring buffer; tags
// are verified in loop().
#pragma once
#include <stdint.h>

#include "addressing.h"
#include "auth.h"
#include "defaults.h"
#include "frame.h"
#include "hal.h"
#include "messages.h"
#include "ring_buffer.h"
#include "schedule.h"

namespace rssilink {

constexpr uint8_t kFirmwareMajor = 2;
constexpr uint8_t kFirmwareMinor = 1;  // 2.1: HEADING frames
constexpr uint8_t kFirmwarePatch = 0;

constexpr size_t kMaxRadioPayload = kMaxPacketSize;  // longer payloads are refused in the callback
constexpr size_t kPendingSlots = DEFAULT_PENDING_READINGS;
constexpr size_t kScanCandidates = DEFAULT_SCAN_CANDIDATES;
static_assert(node_mask_fits(DEFAULT_NODE_ID_MASK),
              "DEFAULT_NODE_ID_MASK: 1..10 node ids (the SDK's encrypted-peer limit in station mode)");
static_assert(kPendingSlots >= 1 && kScanCandidates >= 1, "at least one slot each");

struct CoordinatorConfig {
    uint32_t node_id_mask = DEFAULT_NODE_ID_MASK;
    uint32_t baud = DEFAULT_SERIAL_BAUD;
    uint32_t status_period_ms = DEFAULT_STATUS_PERIOD_MS;
    uint32_t rescan_silence_ms = DEFAULT_RESCAN_SILENCE_MS;
    uint32_t scan_retry_base_ms = DEFAULT_SCAN_RETRY_BASE_MS;
    uint32_t scan_retry_max_ms = DEFAULT_SCAN_RETRY_MAX_MS;
    uint8_t initial_channel = DEFAULT_WIFI_CHANNEL;
    uint32_t led_blink_ms = DEFAULT_LED_BLINK_MS;
    uint32_t hello_min_interval_ms = DEFAULT_HELLO_MIN_INTERVAL_MS;
    uint32_t challenge_retry_ms = DEFAULT_CHALLENGE_RETRY_MS;
    uint32_t pending_max_age_ms = DEFAULT_PENDING_MAX_AGE_MS;
    uint32_t max_reading_delay_ms = DEFAULT_MAX_READING_DELAY_MS;
    uint32_t reanchor_ms = DEFAULT_REANCHOR_MS;
    uint8_t master_key[kMasterKeySize] = {};  // per-node keys are derived from it, then it is wiped
};

class CoordinatorApp {
public:
    CoordinatorApp(CoordinatorHal& hal, const CoordinatorConfig& config);

    void setup();
    void loop();

    // ESP-NOW receive callback body: refuse by MAC and size, copy, return.
    void on_radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len);
    // An SDK call of the glue failed (FaultBit): reported in HEALTH, shown on the LED.
    void set_fault(uint32_t fault_bits) { faults_ |= fault_bits; }
    // The station MAC the radio really has (HELLO reports it; default: the rule's).
    void set_station_mac(const uint8_t mac[6]);

    uint8_t channel() const { return channel_; }
    bool scanning() const { return scanning_; }
    const Status& status() const { return status_; }
    const Health& health() const { return health_; }
    uint32_t frames_written() const { return frames_written_; }

private:
    struct RxSlot {
        uint8_t node_index;
        uint8_t len;
        uint8_t data[kMaxRadioPayload];
        uint32_t arrival_ms;
    };
    struct Pending {
        NodePacket packet;
        uint32_t arrival_ms;
    };
    // Per node: the confirmed session and its last counter, the sequence
    // accounting, and the handshake for a session not confirmed yet.
    struct Track {
        bool confirmed;
        uint32_t session;
        bool have_retired;
        uint32_t retired_session;  // the last session refuted or left: refused without asking
        bool have_counter;
        uint32_t last_counter;
        bool have_seq;
        uint16_t last_seq;
        bool have_anchor;
        uint32_t anchor;          // arrival - node_ms of the last accepted answer (mod 2^32)
        uint32_t anchor_due_ms;   // when to challenge a confirmed node again
        bool challenge_open;
        uint32_t challenge_ms;
        uint8_t nonce[kNonceSize];
        bool have_last_nonce;
        uint8_t last_nonce[kNonceSize];  // of the last accepted confirm (its duplicates are benign)
        uint8_t pending_count;
        Pending pending[kPendingSlots];
    };

    void handle(const RxSlot& slot, uint32_t now);
    void handle_reading(int index, const RxSlot& slot, uint32_t now);
    void handle_confirm(int index, const RxSlot& slot, uint32_t now);
    void accept(int index, const NodePacket& p, uint32_t arrival_ms, uint32_t now);
    void hold(int index, const NodePacket& p, uint32_t arrival_ms, uint32_t now);
    void send_challenge(int index, uint32_t now);
    void service_handshakes(uint32_t now);
    void refresh_counters();
    int index_of_id(uint8_t node_id) const;
    bool queue_frame(const uint8_t* frame, size_t len);
    void send_hello(uint8_t reason, uint32_t now);
    void send_status(uint32_t now);
    void follow_channel(uint32_t now);
    void tune(uint8_t channel);
    void read_requests(uint32_t now);
    void drain_serial();
    void show_status(uint32_t now);

    CoordinatorHal& hal_;
    CoordinatorConfig config_;
    HmacSha256Key keys_[kMaxNodes];
    uint8_t station_mac_[6];
    RingBuffer<RxSlot, DEFAULT_RX_RING_SLOTS> rx_;
    RingBuffer<uint8_t, DEFAULT_TX_QUEUE_BYTES> tx_;
    FrameDecoder requests_;
    PeriodicDeadline status_timer_;
    Backoff scan_backoff_;
    Status status_{};  // counters, sent as STATUS
    Health health_{};  // sent as HEALTH when it has news
    Track tracks_[kMaxNodes]{};
    int8_t index_by_id_[kMaxNodeId + 1];
    // Written only by the receive callback.
    volatile uint32_t cb_unknown_mac_ = 0;
    volatile uint32_t cb_malformed_ = 0;
    uint32_t malformed_ = 0;  // loop()'s share of Health.malformed
    uint32_t faults_ = 0;
    uint8_t channel_ = 0;
    bool scanning_ = false;
    uint8_t candidates_[kScanCandidates] = {};
    uint8_t candidate_count_ = 0, candidate_next_ = 0;
    uint32_t next_scan_ms_ = 0;
    uint32_t last_associated_ms_ = 0;  // last reading from a node associated with the WAP
    uint32_t last_forward_ms_ = 0;
    bool forwarded_any_ = false;
    bool hello_answered_ = false, hello_owed_ = false;
    uint32_t last_hello_answer_ms_ = 0;
    uint32_t frames_written_ = 0;
};

}  // namespace rssilink
