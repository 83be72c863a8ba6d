// Native unit tests of the node and coordinator logic over fake HALs.
#include <string.h>
#include <unity.h>

#include "rssilink.h"

using namespace rssilink;

void setUp(void) {}
void tearDown(void) {}

namespace {

class FakeNodeHal : public NodeHal {
public:
    uint32_t now = 0;
    bool associated = true;
    int8_t rssi = -60;
    int begins = 0;
    NodePacket sent[1000];
    uint32_t sent_at[1000];
    int sent_count = 0;

    uint32_t millis() override { return now; }
    void wifi_begin() override { ++begins; }
    bool wifi_associated() override { return associated; }
    int8_t wifi_rssi() override { return associated ? rssi : kRssiFailure; }
    bool radio_send(const uint8_t* data, uint8_t len) override {
        if (sent_count < 1000 && decode_packet(data, len, &sent[sent_count])) {
            sent_at[sent_count++] = now;
        }
        return true;
    }
    void led(bool) override {}
};

class FakeCoordinatorHal : public CoordinatorHal {
public:
    uint32_t now = 0;
    int scan_result = -1;
    int scans = 0;
    uint8_t channel = 0;
    uint8_t out[16384];
    size_t out_len = 0;
    size_t writable = 128;
    uint8_t in[64];
    size_t in_len = 0, in_pos = 0;

    uint32_t millis() override { return now; }
    void scan_start() override { ++scans; }
    int scan_poll() override { return scan_result; }
    void set_channel(uint8_t ch) override { channel = ch; }
    size_t serial_writable() override { return writable; }
    size_t serial_write(const uint8_t* data, size_t len) override {
        for (size_t i = 0; i < len && out_len < sizeof out; ++i) out[out_len++] = data[i];
        return len;
    }
    int serial_read() override { return in_pos < in_len ? in[in_pos++] : -1; }
    void led(bool) override {}
};

// Every message the coordinator has written, decoded.
struct Capture {
    Reading readings[300];
    int reading_count = 0, hello_count = 0, status_count = 0;
    Hello last_hello{};
    Status last_status{};
    DecoderCounters counters{};
};

Capture decode_output(const FakeCoordinatorHal& hal) {
    Capture c;
    FrameDecoder d;
    for (size_t i = 0; i < hal.out_len; ++i) {
        if (!d.feed(hal.out[i])) continue;
        if (d.type() == kMsgReading && c.reading_count < 300) {
            if (d.take(&c.readings[c.reading_count])) ++c.reading_count;
        } else if (d.type() == kMsgHello && d.take(&c.last_hello)) {
            ++c.hello_count;
        } else if (d.type() == kMsgStatus && d.take(&c.last_status)) {
            ++c.status_count;
        }
    }
    c.counters = d.counters();
    return c;
}

void mac_for(uint8_t id, uint8_t mac[6]) {
    const uint8_t prefix[5] = DEFAULT_MAC_PREFIX;
    memcpy(mac, prefix, 5);
    mac[5] = id;
}

void send_packet(CoordinatorApp& app, uint8_t id, uint16_t seq, uint8_t flags = kFlagAssociated,
                 uint32_t node_ms = 0) {
    uint8_t mac[6], bytes[kNodePacketSize];
    mac_for(id, mac);
    if (node_ms == 0) node_ms = seq * 50u;
    encode_packet(NodePacket{id, role_for_id(id), seq, node_ms, -55, flags}, bytes);
    app.on_radio_receive(mac, bytes, sizeof bytes);
}

void run_node(NodeApp& app, FakeNodeHal& hal, uint32_t until_ms) {
    while (hal.now < until_ms) {
        hal.now += 1;
        app.loop();
    }
}

}  // namespace

void test_node_samples_every_period_with_increasing_seq() {
    FakeNodeHal hal;
    NodeApp app(hal, NodeConfig{3, kRoleReference});
    app.setup();
    app.loop();
    run_node(app, hal, 1000);
    TEST_ASSERT_EQUAL(21, hal.sent_count);  // t = 0, 50, ..., 1000
    for (int i = 0; i < hal.sent_count; ++i) {
        TEST_ASSERT_EQUAL(i, hal.sent[i].seq);
        TEST_ASSERT_EQUAL(static_cast<uint32_t>(50 * i), hal.sent_at[i]);
        TEST_ASSERT_EQUAL(3, hal.sent[i].node_id);
        TEST_ASSERT_EQUAL(kRoleReference, hal.sent[i].role);
        TEST_ASSERT_EQUAL(i == 0 ? kFlagBoot | kFlagAssociated : kFlagAssociated,
                          hal.sent[i].flags);
    }
}

void test_node_flags_changed_values_and_late_samples() {
    FakeNodeHal hal;
    NodeApp app(hal, NodeConfig{0, kRoleTarget});
    app.setup();
    app.loop();           // seq 0 at t=0
    hal.rssi = -61;
    run_node(app, hal, 50);   // seq 1: changed
    run_node(app, hal, 100);  // seq 2: same value
    hal.now = 260;            // loop() stalled past three deadlines (150, 200, 250)
    app.loop();
    TEST_ASSERT_EQUAL(4, hal.sent_count);
    TEST_ASSERT_TRUE(hal.sent[1].flags & kFlagChanged);
    TEST_ASSERT_FALSE(hal.sent[2].flags & kFlagChanged);
    TEST_ASSERT_TRUE(hal.sent[3].flags & kFlagLate);
    TEST_ASSERT_EQUAL(5, hal.sent[3].seq);  // 3 and 4 were never sampled: a visible gap
    run_node(app, hal, 300);
    TEST_ASSERT_EQUAL(6, hal.sent[4].seq);
    TEST_ASSERT_EQUAL(300u, hal.sent_at[4]);  // back on the original grid
    TEST_ASSERT_EQUAL(2, app.counters().missed_deadlines);
}

void test_node_keeps_schedule_and_backs_off_without_wap() {
    FakeNodeHal hal;
    NodeApp app(hal, NodeConfig{1, kRoleReference});
    app.setup();
    app.loop();
    run_node(app, hal, 1000);
    hal.associated = false;  // the WAP disappears
    run_node(app, hal, 20000);
    // Sampling never stopped: one packet per deadline, all flagged.
    TEST_ASSERT_EQUAL(401, hal.sent_count);
    for (int i = 21; i < hal.sent_count; ++i) {
        TEST_ASSERT_FALSE(hal.sent[i].flags & kFlagAssociated);
        TEST_ASSERT_TRUE(hal.sent[i].flags & kFlagRssiFailed);
        TEST_ASSERT_EQUAL(i, hal.sent[i].seq);
    }
    // Retries after 0.5, 1, 2, 4 ... s of backoff (each attempt may take 8 s):
    // a handful of attempts in 19 s, not one per loop.
    TEST_ASSERT_TRUE(hal.begins >= 2 && hal.begins <= 4);
    TEST_ASSERT_TRUE(app.link() != NodeApp::Link::kAssociated);
    hal.associated = true;
    run_node(app, hal, 20100);
    TEST_ASSERT_TRUE(app.link() == NodeApp::Link::kAssociated);
    TEST_ASSERT_TRUE(hal.sent[hal.sent_count - 1].flags & kFlagAssociated);
}

void test_coordinator_forwards_with_arrival_stamp() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    app.setup();
    for (uint16_t seq = 0; seq < 20; ++seq) {
        hal.now = 1000u + seq * 50u;
        send_packet(app, 0, seq);
        send_packet(app, 4, seq);
        app.loop();
    }
    for (int i = 0; i < 10; ++i) app.loop();  // drain the TX queue
    const Capture c = decode_output(hal);
    TEST_ASSERT_EQUAL(40, c.reading_count);
    TEST_ASSERT_EQUAL(1, c.hello_count);  // at boot
    TEST_ASSERT_EQUAL(0, c.last_hello.reason);
    TEST_ASSERT_EQUAL(DEFAULT_WIFI_CHANNEL, c.last_hello.channel);
    TEST_ASSERT_EQUAL(0, c.counters.crc_failures);
    TEST_ASSERT_EQUAL(1000u, c.readings[0].coord_ms);
    TEST_ASSERT_EQUAL(1950u, c.readings[39].coord_ms);
    TEST_ASSERT_EQUAL(19, c.readings[39].seq);
    TEST_ASSERT_EQUAL(4, c.readings[39].node_id);
}

void test_coordinator_rejects_unknown_macs_and_bad_payloads() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});  // ids 0-4
    app.setup();
    send_packet(app, 9, 0);  // not configured
    uint8_t mac[6], bytes[kNodePacketSize];
    mac_for(2, mac);
    encode_packet(NodePacket{3, kRoleReference, 0, 0, -50, 0}, bytes);  // id != MAC's id
    app.on_radio_receive(mac, bytes, sizeof bytes);
    app.on_radio_receive(mac, bytes, 5);  // short
    app.loop();
    TEST_ASSERT_EQUAL(3, app.status().rejected);
    TEST_ASSERT_EQUAL(0, app.status().nodes[2].received);
}

void test_coordinator_sequence_accounting_with_wrap() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    app.setup();
    const uint16_t seqs[] = {65533, 65534, 65535, 0, 1, 1, 4, 0, 0, 1, 9, 2};
    const uint8_t boot = kFlagBoot | kFlagAssociated;
    const uint8_t flags[] = {1, 1, 1, 1, 1, 1, 1, boot, boot, 1, 1, 1};
    // After the reboot the node's clock restarts too: node_ms 300, 350, ...
    const uint32_t ms[] = {0, 0, 0, 0, 0, 0, 0, 300, 300, 350, 750, 400};
    for (int i = 0; i < 12; ++i) send_packet(app, 1, seqs[i], flags[i], ms[i]);
    app.loop();
    const NodeCounters& n = app.status().nodes[1];
    TEST_ASSERT_EQUAL(12, n.received);
    TEST_ASSERT_EQUAL(2, n.duplicates);  // the second 1, the repeated BOOT frame
    TEST_ASSERT_EQUAL(2 + 7, n.missed);  // 2, 3 and 2..8; the reboot to 0 and the step back to 2 are no gaps
    TEST_ASSERT_EQUAL(10, n.forwarded);
}

void test_coordinator_ring_overflow_counted_not_blocking() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    app.setup();
    for (uint16_t seq = 0; seq < DEFAULT_RX_RING_SLOTS + 5; ++seq) send_packet(app, 0, seq);
    app.loop();
    TEST_ASSERT_EQUAL(5, app.status().ring_overflows);
    TEST_ASSERT_EQUAL(DEFAULT_RX_RING_SLOTS, app.status().nodes[0].forwarded);
}

void test_coordinator_serial_overflow_drops_whole_frames() {
    FakeCoordinatorHal hal;
    hal.writable = 0;  // the UART accepts nothing: the TX queue fills up
    CoordinatorApp app(hal, CoordinatorConfig{});
    app.setup();
    uint16_t seq = 0;
    for (int round = 0; round < 200; ++round) {
        for (int k = 0; k < 4; ++k) send_packet(app, 0, seq++);
        app.loop();
    }
    const NodeCounters& n = app.status().nodes[0];
    TEST_ASSERT_TRUE(n.dropped > 0);
    TEST_ASSERT_EQUAL(800, n.forwarded + n.dropped);
    hal.writable = 128;
    for (int i = 0; i < 200; ++i) app.loop();
    const Capture c = decode_output(hal);
    TEST_ASSERT_EQUAL(0, c.counters.crc_failures);  // never half a frame on the wire
    TEST_ASSERT_EQUAL(n.forwarded, static_cast<uint32_t>(c.reading_count));
    TEST_ASSERT_TRUE(app.status().serial_overflows >= n.dropped);
}

void test_coordinator_status_every_second_and_hello_on_request() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    app.setup();
    uint8_t body = 0;
    hal.in_len = encode_frame(kMsgHelloRequest, &body, 0, hal.in, sizeof hal.in);
    for (hal.now = 0; hal.now <= 5000; ++hal.now) {
        if (hal.now % 50 == 0) send_packet(app, 2, static_cast<uint16_t>(hal.now / 50));
        app.loop();
    }
    for (int i = 0; i < 3; ++i) app.loop();  // the last STATUS is longer than the UART FIFO
    const Capture c = decode_output(hal);
    TEST_ASSERT_EQUAL(5, c.status_count);
    TEST_ASSERT_EQUAL(5000u, c.last_status.coord_ms);
    TEST_ASSERT_EQUAL(5, c.last_status.node_count);
    TEST_ASSERT_EQUAL(2, c.last_status.nodes[2].node_id);
    TEST_ASSERT_EQUAL(101, c.last_status.nodes[2].forwarded);  // t = 0, 50, ..., 5000
    TEST_ASSERT_EQUAL(2, c.hello_count);
    TEST_ASSERT_EQUAL(kHelloRequest, c.last_hello.reason);
    TEST_ASSERT_EQUAL(0, hal.scans);  // nodes heard on the configured channel: no scan
}

void test_coordinator_follows_wap_to_new_channel() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    app.setup();
    for (hal.now = 0; hal.now < 2000; ++hal.now) app.loop();
    TEST_ASSERT_EQUAL(0, hal.scans);
    for (; hal.now < 3100; ++hal.now) app.loop();  // silence > DEFAULT_RESCAN_SILENCE_MS
    TEST_ASSERT_EQUAL(1, hal.scans);
    TEST_ASSERT_TRUE(app.scanning());
    hal.scan_result = 0;  // WAP not found: back off
    app.loop();
    hal.scan_result = -1;  // the next scan takes a while
    for (; hal.now < 3900; ++hal.now) app.loop();
    TEST_ASSERT_EQUAL(1, hal.scans);
    for (; hal.now < 4500; ++hal.now) app.loop();
    TEST_ASSERT_EQUAL(2, hal.scans);
    hal.scan_result = 11;
    app.loop();
    TEST_ASSERT_EQUAL(11, hal.channel);
    TEST_ASSERT_EQUAL(11, app.channel());
    for (int i = 0; i < 5; ++i) app.loop();
    const Capture c = decode_output(hal);
    TEST_ASSERT_EQUAL(kHelloChannelChange, c.last_hello.reason);
    TEST_ASSERT_EQUAL(11, c.last_hello.channel);
}

int main() {
    UNITY_BEGIN();
    RUN_TEST(test_node_samples_every_period_with_increasing_seq);
    RUN_TEST(test_node_flags_changed_values_and_late_samples);
    RUN_TEST(test_node_keeps_schedule_and_backs_off_without_wap);
    RUN_TEST(test_coordinator_forwards_with_arrival_stamp);
    RUN_TEST(test_coordinator_rejects_unknown_macs_and_bad_payloads);
    RUN_TEST(test_coordinator_sequence_accounting_with_wrap);
    RUN_TEST(test_coordinator_ring_overflow_counted_not_blocking);
    RUN_TEST(test_coordinator_serial_overflow_drops_whole_frames);
    RUN_TEST(test_coordinator_status_every_second_and_hello_on_request);
    RUN_TEST(test_coordinator_follows_wap_to_new_channel);
    return UNITY_END();
}
