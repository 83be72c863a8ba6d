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
    Confirm confirms[16];
    int confirm_count = 0;
    bool tags_ok = true;
    HmacSha256Key key;  // the node's, to check every tag it sends
    bool radio_send(const uint8_t* data, uint8_t len) override {
        tags_ok = tags_ok && verify(key, data, len);
        if (sent_count < 1000 && decode_packet(data, len, &sent[sent_count])) {
            sent_at[sent_count++] = now;
        } else if (confirm_count < 16 && decode_packet(data, len, &confirms[confirm_count])) {
            ++confirm_count;
        }
        return true;
    }
    uint32_t draws = 0;
    uint32_t random32() override { return 0x5E55104Eu + 0x01000193u * draws++; }
    void led(bool) override {}
};

class FakeCoordinatorHal : public CoordinatorHal {
public:
    uint32_t now = 0;
    int scan_result = -1;
    int scans = 0;
    uint8_t channel = 0;
    uint8_t out[1 << 17];
    size_t out_len = 0;
    size_t writable = 128;
    uint8_t in[64];
    size_t in_len = 0, in_pos = 0;

    uint8_t scan_channels[4] = {};  // scan_result > 0: this many of these
    struct Sent {
        uint8_t node_id, len;
        uint8_t data[kMaxPacketSize];
    } radio[64];
    int radio_count = 0;
    uint32_t rng = 99;

    uint32_t millis() override { return now; }
    bool scan_start() override {
        ++scans;
        return true;
    }
    int scan_poll(uint8_t* channels, size_t cap) override {
        if (scan_result <= 0) return scan_result;
        if (scan_channels[0] == 0) scan_channels[0] = static_cast<uint8_t>(scan_result);
        const int n = scan_channels[1] ? (scan_channels[2] ? 3 : 2) : 1;
        for (int i = 0; i < n && static_cast<size_t>(i) < cap; ++i) channels[i] = scan_channels[i];
        return n;
    }
    bool set_channel(uint8_t ch) override {
        channel = ch;
        return true;
    }
    bool radio_send(uint8_t node_id, const uint8_t* data, uint8_t len) override {
        if (radio_count < 64) {
            radio[radio_count].node_id = node_id;
            radio[radio_count].len = len;
            memcpy(radio[radio_count].data, data, len);
            ++radio_count;
        }
        return true;
    }
    void random_bytes(uint8_t* out, size_t len) override {
        for (size_t i = 0; i < len; ++i) {
            rng = rng * 1103515245u + 12345u;
            out[i] = static_cast<uint8_t>(rng >> 16);
        }
    }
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

const uint8_t kMaster[kMasterKeySize] = {};  // CoordinatorConfig{}'s default

HmacSha256Key key_for(uint8_t id) {
    uint8_t key[kNodeKeySize];
    derive_node_key(kMaster, id, key);
    return HmacSha256Key(key, sizeof key);
}

// The radio side of the nodes for the coordinator tests: each node's session
// and counter, authentic packets, and answers to the coordinator's challenges.
struct Nodes {
    uint32_t session[kMaxNodeId + 1];
    uint32_t counter[kMaxNodeId + 1] = {};
    uint32_t node_ms[kMaxNodeId + 1] = {};  // of each node's last reading
    uint8_t last[kMaxNodeId + 1][kMaxPacketSize];
    bool answer = true;  // a node that is off does not answer
    Nodes() {
        for (uint8_t id = 0; id <= kMaxNodeId; ++id) session[id] = 1000u + id;
    }
    void reboot(uint8_t id) {
        session[id] += 0x10000u;
        counter[id] = 0;
    }
};

void send_packet(CoordinatorApp& app, Nodes& nodes, uint8_t id, uint16_t seq,
                 uint8_t flags = kFlagAssociated, uint32_t node_ms = 0) {
    uint8_t mac[6];
    node_mac(id, mac);
    if (node_ms == 0) node_ms = seq * 50u;
    nodes.node_ms[id] = node_ms;
    const NodePacket p{id, role_for_id(id), seq, node_ms, -55, flags, nodes.session[id],
                       nodes.counter[id]++};
    const size_t n = encode_packet(p, key_for(id), nodes.last[id]);
    app.on_radio_receive(mac, nodes.last[id], static_cast<uint8_t>(n));
}

// The same bytes again (a retransmission after a lost ack, or a replay).
void resend_last(CoordinatorApp& app, Nodes& nodes, uint8_t id) {
    uint8_t mac[6];
    node_mac(id, mac);
    app.on_radio_receive(mac, nodes.last[id], kReadingPacketSize);
}

// Each node answers the challenges the coordinator sent since the last call.
void answer_challenges(CoordinatorApp& app, FakeCoordinatorHal& hal, Nodes& nodes) {
    for (int i = 0; i < hal.radio_count && nodes.answer; ++i) {
        Challenge c;
        const uint8_t id = hal.radio[i].node_id;
        if (!decode_packet(hal.radio[i].data, hal.radio[i].len, &c) || c.node_id != id ||
            !verify(key_for(id), hal.radio[i].data, hal.radio[i].len)) {
            continue;
        }
        Confirm answer{id, nodes.session[id], nodes.counter[id], nodes.node_ms[id], {}};
        memcpy(answer.nonce, c.nonce, kNonceSize);
        uint8_t bytes[kConfirmPacketSize], mac[6];
        encode_packet(answer, key_for(id), bytes);
        node_mac(id, mac);
        app.on_radio_receive(mac, bytes, sizeof bytes);
    }
    hal.radio_count = 0;
}

// loop(), the nodes answer, loop() again.
void pump(CoordinatorApp& app, FakeCoordinatorHal& hal, Nodes& nodes) {
    app.loop();
    answer_challenges(app, hal, nodes);
    app.loop();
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
    Nodes nodes;
    app.setup();
    for (uint16_t seq = 0; seq < 20; ++seq) {
        hal.now = 1000u + seq * 50u;
        send_packet(app, nodes, 0, seq);
        send_packet(app, nodes, 4, seq);
        pump(app, hal, nodes);  // the first readings wait for the nodes' answers
    }
    for (int i = 0; i < 10; ++i) app.loop();  // drain the TX queue
    const Capture c = decode_output(hal);
    TEST_ASSERT_EQUAL(40, c.reading_count);
    TEST_ASSERT_EQUAL(1, c.hello_count);  // at boot
    TEST_ASSERT_EQUAL(0, c.last_hello.reason);
    TEST_ASSERT_EQUAL(DEFAULT_WIFI_CHANNEL, c.last_hello.channel);
    TEST_ASSERT_EQUAL(0, c.counters.crc_failures);
    TEST_ASSERT_EQUAL(1000u, c.readings[0].coord_ms);  // held readings keep their arrival stamp
    TEST_ASSERT_EQUAL(1950u, c.readings[39].coord_ms);
    TEST_ASSERT_EQUAL(19, c.readings[39].seq);
    TEST_ASSERT_EQUAL(4, c.readings[39].node_id);
    TEST_ASSERT_EQUAL(2, app.health().challenges_sent);  // one per node, once
    TEST_ASSERT_EQUAL(2, app.health().confirms_accepted);
    TEST_ASSERT_EQUAL(0, app.status().rejected);
}

void test_coordinator_rejects_unknown_macs_and_bad_payloads() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});  // ids 0-4
    Nodes nodes;
    app.setup();
    send_packet(app, nodes, 9, 0);  // not configured
    uint8_t mac[6], bytes[kReadingPacketSize];
    node_mac(2, mac);
    encode_packet(NodePacket{3, kRoleReference, 0, 0, -50, 0, 1, 0}, key_for(3), bytes);
    app.on_radio_receive(mac, bytes, sizeof bytes);  // id != MAC's id
    app.on_radio_receive(mac, bytes, 12);            // a version-1 size
    app.loop();
    TEST_ASSERT_EQUAL(3, app.status().rejected);
    TEST_ASSERT_EQUAL(1, app.health().unknown_mac);
    TEST_ASSERT_EQUAL(2, app.health().malformed);
    TEST_ASSERT_EQUAL(0, app.status().nodes[2].received);
    // Frames from unknown MACs never take a ring slot: a flood of them before
    // loop() runs costs the nodes nothing.
    uint8_t stranger[6] = {0x02, 0x52, 0x53, 0x53, 0x49, 0x1E};
    for (int i = 0; i < 500; ++i) app.on_radio_receive(stranger, bytes, sizeof bytes);
    send_packet(app, nodes, 1, 0);
    pump(app, hal, nodes);
    TEST_ASSERT_EQUAL(0, app.status().ring_overflows);
    TEST_ASSERT_EQUAL(1, app.status().nodes[1].forwarded);
}

// Packets from a node's MAC with a tag made under any other key: counted as
// forgeries, never forwarded, never challenged.
void test_coordinator_refuses_forged_packets() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    send_packet(app, nodes, 0, 0);
    pump(app, hal, nodes);
    uint8_t mac[6], bytes[kMaxPacketSize];
    node_mac(0, mac);
    uint8_t wrong_master[kMasterKeySize] = {1}, wrong_key[kNodeKeySize];
    derive_node_key(wrong_master, 0, wrong_key);
    const HmacSha256Key forger(wrong_key, sizeof wrong_key);
    for (uint32_t k = 0; k < 200; ++k) {
        // Same session, higher counters: only the tag can give them away.
        encode_packet(NodePacket{0, kRoleTarget, static_cast<uint16_t>(1 + k), 50 * k, -30,
                                 kFlagAssociated, nodes.session[0], 100 + k},
                      forger, bytes);
        app.on_radio_receive(mac, bytes, kReadingPacketSize);
        if (k % 16 == 0) app.loop();
    }
    encode_packet(Confirm{0, 77, 0, 0, {}}, forger, bytes);  // a forged answer
    app.on_radio_receive(mac, bytes, kConfirmPacketSize);
    app.loop();
    TEST_ASSERT_EQUAL(201, app.health().bad_tag);
    TEST_ASSERT_EQUAL(201, app.status().rejected);
    TEST_ASSERT_EQUAL(1, app.status().nodes[0].forwarded);
    TEST_ASSERT_EQUAL(1, app.health().challenges_sent);
    send_packet(app, nodes, 0, 1);  // the genuine node is not disturbed
    app.loop();
    TEST_ASSERT_EQUAL(2, app.status().nodes[0].forwarded);
}

// Recorded packets played back: within the session (old counters) and after
// the node rebooted into a new session. None is forwarded; the node's own
// readings all are, including those of the new session before its answer.
void test_coordinator_refuses_replays_across_reboot() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    uint8_t recorded[10][kReadingPacketSize];
    for (uint16_t seq = 0; seq < 10; ++seq) {
        send_packet(app, nodes, 3, seq);
        memcpy(recorded[seq], nodes.last[3], kReadingPacketSize);
        pump(app, hal, nodes);
    }
    uint8_t mac[6];
    node_mac(3, mac);
    for (int k = 0; k < 8; ++k) app.on_radio_receive(mac, recorded[k], kReadingPacketSize);
    app.loop();
    TEST_ASSERT_EQUAL(8, app.health().replayed);
    nodes.reboot(3);
    send_packet(app, nodes, 3, 0, kFlagAssociated | kFlagBoot, 300);
    // The recording of the old boot arrives while the new session is unconfirmed.
    for (int k = 0; k < 3; ++k) app.on_radio_receive(mac, recorded[k], kReadingPacketSize);
    pump(app, hal, nodes);
    for (uint16_t seq = 1; seq < 5; ++seq) {
        send_packet(app, nodes, 3, seq, kFlagAssociated, 300 + 50u * seq);
        pump(app, hal, nodes);
    }
    for (int k = 0; k < 10; ++k) app.on_radio_receive(mac, recorded[k], kReadingPacketSize);
    pump(app, hal, nodes);
    for (int i = 0; i < 20; ++i) app.loop();
    const NodeCounters& n = app.status().nodes[3];
    TEST_ASSERT_EQUAL(15, n.forwarded);
    TEST_ASSERT_EQUAL(0, n.missed);
    TEST_ASSERT_EQUAL(8 + 3 + 10, app.health().replayed);
    TEST_ASSERT_EQUAL(0, app.health().bad_tag);
    const Capture c = decode_output(hal);
    TEST_ASSERT_EQUAL(15, c.reading_count);
    TEST_ASSERT_EQUAL(300u, c.readings[10].node_ms);  // the new boot's BOOT reading came through
    // An old answer played back to a new challenge does not fit its nonce.
    TEST_ASSERT_EQUAL(2, app.health().confirms_accepted);
}

// A reading the coordinator never heard, played in later (recorded on the air,
// or held back by a jammer-relay): authentic and with a new counter, but stale
// by the node's own clock against the anchor its last answer gave.
void test_coordinator_refuses_stale_readings() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    hal.now = 1000;
    send_packet(app, nodes, 0, 0, kFlagAssociated, 500);
    pump(app, hal, nodes);  // anchor: arrival 1000 - node_ms 500
    uint8_t mac[6], held[kReadingPacketSize];
    node_mac(0, mac);
    const NodePacket p{0, kRoleTarget, 1, 550, -50, kFlagAssociated, nodes.session[0],
                       nodes.counter[0]++};
    encode_packet(p, key_for(0), held);  // taken at node_ms 550, never delivered
    hal.now = 1600;  // 550 ms late
    app.on_radio_receive(mac, held, sizeof held);
    app.loop();
    TEST_ASSERT_EQUAL(1, app.health().stale);
    TEST_ASSERT_EQUAL(1, app.status().nodes[0].forwarded);
    send_packet(app, nodes, 0, 2, kFlagAssociated, 1100);  // on time: 1600 - 1100 = anchor
    app.loop();
    TEST_ASSERT_EQUAL(2, app.status().nodes[0].forwarded);
    TEST_ASSERT_EQUAL(1, app.status().nodes[0].missed);
}

void test_coordinator_replayed_confirm_refused() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    send_packet(app, nodes, 1, 0);
    app.loop();
    // Answer the challenge, keeping the answer.
    Challenge ch;
    TEST_ASSERT_TRUE(decode_packet(hal.radio[0].data, hal.radio[0].len, &ch));
    Confirm answer{1, nodes.session[1], nodes.counter[1], 0, {}};
    memcpy(answer.nonce, ch.nonce, kNonceSize);
    uint8_t bytes[kConfirmPacketSize], mac[6];
    encode_packet(answer, key_for(1), bytes);
    node_mac(1, mac);
    hal.radio_count = 0;
    app.on_radio_receive(mac, bytes, sizeof bytes);
    app.on_radio_receive(mac, bytes, sizeof bytes);  // a retransmission: benign
    app.loop();
    TEST_ASSERT_EQUAL(0, app.health().replayed);
    TEST_ASSERT_EQUAL(1, app.status().nodes[1].forwarded);
    // The node reboots; an attacker plays the old answer back to the new challenge.
    nodes.reboot(1);
    send_packet(app, nodes, 1, 0, kFlagAssociated | kFlagBoot, 300);
    app.loop();
    TEST_ASSERT_EQUAL(1, hal.radio_count);
    app.on_radio_receive(mac, bytes, sizeof bytes);
    app.loop();
    TEST_ASSERT_EQUAL(1, app.health().replayed);
    TEST_ASSERT_EQUAL(1, app.status().nodes[1].forwarded);  // still held
    answer_challenges(app, hal, nodes);
    app.loop();
    TEST_ASSERT_EQUAL(2, app.status().nodes[1].forwarded);
}

// A node that never answers: its readings are held a while, challenged again
// at the retry interval with fresh nonces, then dropped and counted.
void test_coordinator_unanswered_challenges_retry_and_expire() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    nodes.answer = false;
    app.setup();
    for (hal.now = 0; hal.now < 2000; ++hal.now) {
        if (hal.now % 50 == 0) send_packet(app, nodes, 2, static_cast<uint16_t>(hal.now / 50));
        app.loop();
        answer_challenges(app, hal, nodes);
    }
    TEST_ASSERT_EQUAL(0, app.status().nodes[2].forwarded);
    TEST_ASSERT_EQUAL(40u - DEFAULT_PENDING_READINGS, app.health().unconfirmed_dropped);
    const uint32_t challenges = app.health().challenges_sent;
    TEST_ASSERT_TRUE(challenges >= 19 && challenges <= 21);  // one per retry interval
    nodes.answer = true;
    send_packet(app, nodes, 2, 40);
    pump(app, hal, nodes);
    for (hal.now = 2000; hal.now < 2200; ++hal.now) pump(app, hal, nodes);
    TEST_ASSERT_EQUAL(DEFAULT_PENDING_READINGS, app.status().nodes[2].forwarded);
}

void test_coordinator_sequence_accounting_with_wrap() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    // One boot: 65533 ... 1 wraps, a retransmission of 1, then a jump to 4.
    const uint16_t before[] = {65533, 65534, 65535, 0, 1};
    for (uint16_t seq : before) {
        send_packet(app, nodes, 1, seq, kFlagAssociated, 10);
        pump(app, hal, nodes);
    }
    resend_last(app, nodes, 1);
    send_packet(app, nodes, 1, 4, kFlagAssociated, 10);
    pump(app, hal, nodes);
    // A reboot: BOOT reading twice (retransmission), 1, then a jump to 9.
    nodes.reboot(1);
    send_packet(app, nodes, 1, 0, kFlagAssociated | kFlagBoot, 300);
    resend_last(app, nodes, 1);
    pump(app, hal, nodes);
    send_packet(app, nodes, 1, 1, kFlagAssociated, 350);
    send_packet(app, nodes, 1, 9, kFlagAssociated, 750);
    pump(app, hal, nodes);
    // Another reboot whose BOOT reading was lost: seq 2 of a new session.
    nodes.reboot(1);
    nodes.counter[1] = 2;
    send_packet(app, nodes, 1, 2, kFlagAssociated, 400);
    pump(app, hal, nodes);
    const NodeCounters& n = app.status().nodes[1];
    TEST_ASSERT_EQUAL(12, n.received);
    TEST_ASSERT_EQUAL(2, n.duplicates);  // the second 1, the repeated BOOT reading
    TEST_ASSERT_EQUAL(2 + 7, n.missed);  // 2, 3 and 2..8; a new session is no gap
    TEST_ASSERT_EQUAL(10, n.forwarded);
    TEST_ASSERT_EQUAL(0, app.status().rejected);
}

void test_coordinator_ring_overflow_counted_not_blocking() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    send_packet(app, nodes, 0, 0);
    pump(app, hal, nodes);
    for (uint16_t seq = 1; seq <= DEFAULT_RX_RING_SLOTS + 5; ++seq) send_packet(app, nodes, 0, seq);
    app.loop();
    TEST_ASSERT_EQUAL(5, app.status().ring_overflows);
    TEST_ASSERT_EQUAL(1 + DEFAULT_RX_RING_SLOTS, app.status().nodes[0].forwarded);
}

void test_coordinator_serial_overflow_drops_whole_frames() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    send_packet(app, nodes, 0, 0);
    pump(app, hal, nodes);
    hal.writable = 0;  // the UART accepts nothing: the TX queue fills up
    uint16_t seq = 1;
    for (int round = 0; round < 200; ++round) {
        for (int k = 0; k < 4; ++k) send_packet(app, nodes, 0, seq++);
        app.loop();
    }
    const NodeCounters& n = app.status().nodes[0];
    TEST_ASSERT_TRUE(n.dropped > 0);
    TEST_ASSERT_EQUAL(801, n.forwarded + n.dropped);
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
    Nodes nodes;
    app.setup();
    uint8_t body = 0;
    hal.in_len = encode_frame(kMsgHelloRequest, &body, 0, hal.in, sizeof hal.in);
    for (hal.now = 0; hal.now <= 5000; ++hal.now) {
        if (hal.now % 50 == 0) send_packet(app, nodes, 2, static_cast<uint16_t>(hal.now / 50));
        app.loop();
        answer_challenges(app, hal, nodes);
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
    TEST_ASSERT_EQUAL(0, c.counters.unknown_type);  // nothing to report: no HEALTH frame
}

// A CCU (or anything on the serial line) sending HELLO_REQUEST at line rate:
// one HELLO per interval, and every reading still gets through.
void test_coordinator_hello_request_flood_is_rate_limited() {
    FakeCoordinatorHal hal;
    hal.writable = 12;  // about 115200 baud: 11.5 bytes a millisecond
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    uint8_t body = 0, request[8];
    const size_t n = encode_frame(kMsgHelloRequest, &body, 0, request, sizeof request);
    uint16_t seq = 0;
    for (hal.now = 0; hal.now < 10000; ++hal.now) {
        // Requests back to back: the whole 64-byte input budget of each loop().
        hal.in_len = 0;
        while (hal.in_len + n <= sizeof hal.in) {
            memcpy(hal.in + hal.in_len, request, n);
            hal.in_len += n;
        }
        hal.in_pos = 0;
        if (hal.now % 10 == 0) {  // five nodes at 20 Hz
            for (uint8_t id = 0; id < 5; ++id) send_packet(app, nodes, id, seq);
            ++seq;
        }
        app.loop();
        answer_challenges(app, hal, nodes);
    }
    for (int i = 0; i < 100; ++i) app.loop();
    FrameDecoder d;
    int readings = 0, hellos = 0;
    for (size_t i = 0; i < hal.out_len; ++i) {
        if (!d.feed(hal.out[i])) continue;
        readings += d.type() == kMsgReading;
        hellos += d.type() == kMsgHello;
    }
    TEST_ASSERT_TRUE(hal.out_len < sizeof hal.out);
    TEST_ASSERT_EQUAL(5 * 1000, readings);
    TEST_ASSERT_TRUE(hellos >= 20 && hellos <= 22);  // boot + one per 500 ms
    TEST_ASSERT_TRUE(app.health().hello_requests_deferred > 10000);
    for (uint8_t id = 0; id < 5; ++id) TEST_ASSERT_EQUAL(0, app.status().nodes[id].dropped);
}

void test_coordinator_reports_health_only_with_news() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.set_fault(kFaultEspNowPeer);
    app.setup();
    for (hal.now = 0; hal.now <= 1000; ++hal.now) app.loop();
    for (int i = 0; i < 3; ++i) app.loop();
    FrameDecoder d;
    int health_frames = 0;
    Health h{};
    for (size_t i = 0; i < hal.out_len; ++i) {
        if (d.feed(hal.out[i]) && d.type() == kMsgHealth && d.take(&h)) ++health_frames;
    }
    TEST_ASSERT_EQUAL(1, health_frames);
    TEST_ASSERT_EQUAL(kFaultEspNowPeer, h.faults);
    TEST_ASSERT_EQUAL(1000u, h.coord_ms);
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

// Several BSSIDs carry the SSID: the strongest here is on channel 1, the nodes
// joined the one on 11. The coordinator tries the candidates in turn.
void test_coordinator_tries_every_channel_the_ssid_is_on() {
    FakeCoordinatorHal hal;
    CoordinatorApp app(hal, CoordinatorConfig{});
    Nodes nodes;
    app.setup();
    hal.scan_result = 2;
    hal.scan_channels[0] = 1;
    hal.scan_channels[1] = 11;
    for (hal.now = 0; hal.now < 3002; ++hal.now) app.loop();
    TEST_ASSERT_EQUAL(1, hal.scans);
    TEST_ASSERT_EQUAL(1, app.channel());
    for (; hal.now < 6100; ++hal.now) app.loop();  // silence on 1: next candidate, no scan
    TEST_ASSERT_EQUAL(11, app.channel());
    TEST_ASSERT_EQUAL(1, hal.scans);
    for (uint16_t seq = 0; hal.now < 12000; ++hal.now) {  // the nodes are heard on 11
        if (hal.now % 50 == 0) send_packet(app, nodes, 0, seq++);
        app.loop();
        answer_challenges(app, hal, nodes);
    }
    TEST_ASSERT_EQUAL(11, app.channel());
    TEST_ASSERT_EQUAL(1, hal.scans);
}

void test_node_answers_challenges_and_refuses_bad_ones() {
    FakeNodeHal hal;
    NodeConfig cfg{2, kRoleReference};
    uint8_t master[kMasterKeySize] = {7};
    derive_node_key(master, 2, cfg.node_key);
    hal.key.set(cfg.node_key, kNodeKeySize);
    const HmacSha256Key key(cfg.node_key, kNodeKeySize);
    NodeApp app(hal, cfg);
    app.setup();
    run_node(app, hal, 120);  // readings 0, 1, 2
    uint8_t coord[6], other[6], bytes[kChallengePacketSize];
    coordinator_mac(coord);
    node_mac(4, other);
    encode_packet(Challenge{2, {1, 2, 3, 4, 5, 6, 7, 8}}, key, bytes);
    app.on_radio_receive(other, bytes, sizeof bytes);  // not from the coordinator: ignored
    run_node(app, hal, 125);
    TEST_ASSERT_EQUAL(0, hal.confirm_count);
    app.on_radio_receive(coord, bytes, sizeof bytes);
    run_node(app, hal, 130);
    TEST_ASSERT_EQUAL(1, hal.confirm_count);
    TEST_ASSERT_EQUAL(app.session(), hal.confirms[0].session);
    TEST_ASSERT_EQUAL(0x5E55104Eu, hal.confirms[0].session);
    TEST_ASSERT_EQUAL(3, hal.confirms[0].counter);  // the next reading's counter
    TEST_ASSERT_EQUAL(8, hal.confirms[0].nonce[7]);
    app.on_radio_receive(coord, bytes, sizeof bytes);  // the same nonce again
    run_node(app, hal, 200);
    encode_packet(Challenge{3, {9}}, key, bytes);  // another node's id
    app.on_radio_receive(coord, bytes, sizeof bytes);
    run_node(app, hal, 230);
    encode_packet(Challenge{2, {9}}, key, bytes);
    bytes[sizeof bytes - 1] ^= 1;  // a forged tag
    app.on_radio_receive(coord, bytes, sizeof bytes);
    run_node(app, hal, 260);
    TEST_ASSERT_EQUAL(1, hal.confirm_count);
    TEST_ASSERT_EQUAL(3, app.counters().challenges_refused);
    TEST_ASSERT_TRUE(hal.tags_ok);  // every reading and answer verifies under the node's key
    for (int i = 0; i < hal.sent_count; ++i) TEST_ASSERT_EQUAL(i, hal.sent[i].counter);
}

// The node and coordinator apps over one fake radio, as in the SIL: the node
// reboots mid-run and nothing is lost or replayed.
void test_node_and_coordinator_handshake_end_to_end() {
    FakeCoordinatorHal chal;
    CoordinatorConfig ccfg;
    ccfg.master_key[0] = 7;
    CoordinatorApp coord(chal, ccfg);
    FakeNodeHal nhal;
    NodeConfig ncfg{0, kRoleTarget};
    uint8_t master[kMasterKeySize] = {7};
    derive_node_key(master, 0, ncfg.node_key);
    nhal.key.set(ncfg.node_key, kNodeKeySize);
    NodeApp* node = new NodeApp(nhal, ncfg);
    coord.setup();
    node->setup();
    uint8_t node_addr[6], coord_addr[6];
    node_mac(0, node_addr);
    coordinator_mac(coord_addr);
    int delivered = 0, boots = 1;
    for (uint32_t t = 0; t < 3000; ++t) {
        chal.now = t;
        nhal.now = t - (boots == 1 ? 0 : 1500);
        if (t == 1500) {  // power cycle: a new app, a new session
            delete node;
            nhal.sent_count = nhal.confirm_count = 0;
            ++boots;
            nhal.now = 0;
            node = new NodeApp(nhal, ncfg);
            node->setup();
        }
        const int before = nhal.sent_count, confirms_before = nhal.confirm_count;
        node->loop();
        // Whatever the node sent this step reaches the coordinator.
        uint8_t bytes[kMaxPacketSize];
        for (int i = before; i < nhal.sent_count; ++i) {
            const NodePacket& p = nhal.sent[i];
            coord.on_radio_receive(node_addr, bytes,
                                   static_cast<uint8_t>(encode_packet(p, HmacSha256Key(ncfg.node_key, kNodeKeySize), bytes)));
            ++delivered;
        }
        for (int i = confirms_before; i < nhal.confirm_count; ++i) {
            coord.on_radio_receive(node_addr, bytes,
                                   static_cast<uint8_t>(encode_packet(nhal.confirms[i], HmacSha256Key(ncfg.node_key, kNodeKeySize), bytes)));
        }
        coord.loop();
        for (int i = 0; i < chal.radio_count; ++i) {
            node->on_radio_receive(coord_addr, chal.radio[i].data, chal.radio[i].len);
        }
        chal.radio_count = 0;
    }
    for (int i = 0; i < 50; ++i) coord.loop();
    TEST_ASSERT_EQUAL(delivered, static_cast<int>(coord.status().nodes[0].forwarded));
    TEST_ASSERT_EQUAL(0, coord.status().rejected);
    TEST_ASSERT_EQUAL(2, coord.health().confirms_accepted);
    delete node;
}

int main() {
    UNITY_BEGIN();
    RUN_TEST(test_node_samples_every_period_with_increasing_seq);
    RUN_TEST(test_node_flags_changed_values_and_late_samples);
    RUN_TEST(test_node_keeps_schedule_and_backs_off_without_wap);
    RUN_TEST(test_coordinator_forwards_with_arrival_stamp);
    RUN_TEST(test_coordinator_rejects_unknown_macs_and_bad_payloads);
    RUN_TEST(test_coordinator_refuses_forged_packets);
    RUN_TEST(test_coordinator_refuses_replays_across_reboot);
    RUN_TEST(test_coordinator_refuses_stale_readings);
    RUN_TEST(test_coordinator_replayed_confirm_refused);
    RUN_TEST(test_coordinator_unanswered_challenges_retry_and_expire);
    RUN_TEST(test_coordinator_sequence_accounting_with_wrap);
    RUN_TEST(test_coordinator_ring_overflow_counted_not_blocking);
    RUN_TEST(test_coordinator_serial_overflow_drops_whole_frames);
    RUN_TEST(test_coordinator_status_every_second_and_hello_on_request);
    RUN_TEST(test_coordinator_hello_request_flood_is_rate_limited);
    RUN_TEST(test_coordinator_reports_health_only_with_news);
    RUN_TEST(test_coordinator_follows_wap_to_new_channel);
    RUN_TEST(test_coordinator_tries_every_channel_the_ssid_is_on);
    RUN_TEST(test_node_answers_challenges_and_refuses_bad_ones);
    RUN_TEST(test_node_and_coordinator_handshake_end_to_end);
    return UNITY_END();
}
