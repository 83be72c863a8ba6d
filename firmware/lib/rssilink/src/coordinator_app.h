// The coordinator firmware's logic: take ESP-NOW frames from the configured
// nodes, stamp their arrival, forward them as READING frames over serial, send
// STATUS every second and HELLO at boot / on request / on a channel change, and
// follow the WAP's channel. The radio callback only copies into a ring buffer.
#pragma once
#include <stdint.h>

#include "defaults.h"
#include "frame.h"
#include "hal.h"
#include "messages.h"
#include "ring_buffer.h"
#include "schedule.h"

namespace rssilink {

constexpr uint8_t kFirmwareMajor = 1;
constexpr uint8_t kFirmwareMinor = 0;
constexpr uint8_t kFirmwarePatch = 0;

constexpr size_t kMaxRadioPayload = 16;  // longer ESP-NOW payloads are rejected anyway

struct CoordinatorConfig {
    uint8_t mac_prefix[5] = DEFAULT_MAC_PREFIX;
    uint8_t mac_suffix = DEFAULT_COORDINATOR_MAC_SUFFIX;
    uint32_t node_id_mask = DEFAULT_NODE_ID_MASK;
    uint32_t baud = DEFAULT_SERIAL_BAUD;
    uint32_t status_period_ms = DEFAULT_STATUS_PERIOD_MS;
    uint32_t rescan_silence_ms = DEFAULT_RESCAN_SILENCE_MS;
    uint32_t scan_retry_base_ms = DEFAULT_SCAN_RETRY_BASE_MS;
    uint32_t scan_retry_max_ms = DEFAULT_SCAN_RETRY_MAX_MS;
    uint8_t initial_channel = DEFAULT_WIFI_CHANNEL;
    uint32_t led_blink_ms = DEFAULT_LED_BLINK_MS;
};

class CoordinatorApp {
public:
    CoordinatorApp(CoordinatorHal& hal, const CoordinatorConfig& config);

    void setup();
    void loop();

    // ESP-NOW receive callback body: copy and return, nothing else.
    void on_radio_receive(const uint8_t* mac, const uint8_t* data, uint8_t len);

    uint8_t channel() const { return channel_; }
    bool scanning() const { return scanning_; }
    const Status& status() const { return status_; }
    uint32_t frames_written() const { return frames_written_; }

private:
    struct RxSlot {
        uint8_t mac[6];
        uint8_t len;
        uint8_t data[kMaxRadioPayload];
        uint32_t arrival_ms;
    };
    struct Track {
        bool have_seq;
        uint16_t last_seq;
        uint32_t last_node_ms;
    };

    void handle(const RxSlot& slot, uint32_t now);
    int node_index(const uint8_t* mac) const;
    bool queue_frame(const uint8_t* frame, size_t len);
    void send_hello(uint8_t reason, uint32_t now);
    void send_status(uint32_t now);
    void follow_channel(uint32_t now);
    void read_requests(uint32_t now);
    void drain_serial();
    void show_status(uint32_t now);

    CoordinatorHal& hal_;
    CoordinatorConfig config_;
    RingBuffer<RxSlot, DEFAULT_RX_RING_SLOTS> rx_;
    RingBuffer<uint8_t, DEFAULT_TX_QUEUE_BYTES> tx_;
    FrameDecoder requests_;
    PeriodicDeadline status_timer_;
    Backoff scan_backoff_;
    Status status_{};  // counters, sent as STATUS
    Track tracks_[kMaxNodes]{};
    uint8_t channel_ = 0;
    bool scanning_ = false;
    uint32_t next_scan_ms_ = 0;
    uint32_t last_associated_ms_ = 0;  // last reading from a node associated with the WAP
    uint32_t last_forward_ms_ = 0;
    bool forwarded_any_ = false;
    uint32_t frames_written_ = 0;
};

}  // namespace rssilink
