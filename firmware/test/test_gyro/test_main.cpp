// Native unit tests of the optional gyro: the MPU-6050 driver over a fake bus,
// the yaw integrator's calibration, integration and bias following, the link
// version 3 reading that carries the heading, and a gyro node through a
// coordinator to the HEADING frame.
#include <math.h>
#include <string.h>
#include <unity.h>

#include "rssilink.h"

using namespace rssilink;

void setUp(void) {}
void tearDown(void) {}

namespace {

constexpr int16_t kLsb = static_cast<int16_t>(mpu6050::kLsbPerDps);

// An MPU-6050 as its registers: writes stick (unless refused), GYRO_ZOUT holds
// whatever rate the test sets, and any transfer can be made to fail.
class FakeMpuBus : public I2cBus {
public:
    uint8_t regs[128] = {};
    uint8_t address = 0x68;
    bool fail_all = false;
    int fail_reads_left = 0;   // the next this many reads fail
    uint8_t sticky_refused = 0;  // a register whose writes do not stick (0: none)
    int writes = 0, reads = 0;

    FakeMpuBus() { regs[mpu6050::kRegWhoAmI] = 0x68; }
    void set_rate(int16_t raw) {
        regs[mpu6050::kRegGyroZoutH] = static_cast<uint8_t>(static_cast<uint16_t>(raw) >> 8);
        regs[mpu6050::kRegGyroZoutH + 1] = static_cast<uint8_t>(raw & 0xFF);
    }
    bool write_register(uint8_t addr, uint8_t reg, uint8_t value) override {
        ++writes;
        if (fail_all || addr != address || reg >= sizeof regs) return false;
        if (reg != sticky_refused) regs[reg] = value;
        return true;
    }
    bool read_registers(uint8_t addr, uint8_t reg, uint8_t* out, size_t len) override {
        ++reads;
        if (fail_all || addr != address || reg + len > sizeof regs) return false;
        if (fail_reads_left > 0) {
            --fail_reads_left;
            return false;
        }
        memcpy(out, regs + reg, len);
        return true;
    }
};

GyroConfig test_config() { return GyroConfig{}; }  // defaults.h's tunables

void test_mpu_begin_sets_up_and_checks_every_register() {
    FakeMpuBus bus;
    Mpu6050 chip(bus, test_config().chip);
    TEST_ASSERT_TRUE(chip.begin());
    TEST_ASSERT_EQUAL(mpu6050::kPwrClockPllX, bus.regs[mpu6050::kRegPwrMgmt1]);
    TEST_ASSERT_EQUAL(DEFAULT_GYRO_SMPLRT_DIV, bus.regs[mpu6050::kRegSmplrtDiv]);
    TEST_ASSERT_EQUAL(DEFAULT_GYRO_DLPF_CFG, bus.regs[mpu6050::kRegConfig]);
    TEST_ASSERT_EQUAL(mpu6050::kGyroFullScale250, bus.regs[mpu6050::kRegGyroConfig]);
    bus.set_rate(-2);  // big-endian on the wire: 0xFF 0xFE
    int16_t raw = 0;
    TEST_ASSERT_TRUE(chip.read_rate_z(&raw));
    TEST_ASSERT_EQUAL(-2, raw);
    bus.set_rate(12345);
    TEST_ASSERT_TRUE(chip.read_rate_z(&raw));
    TEST_ASSERT_EQUAL(12345, raw);

    FakeMpuBus other;
    other.regs[mpu6050::kRegWhoAmI] = 0x98;  // not this register map
    Mpu6050 wrong(other, test_config().chip);
    TEST_ASSERT_FALSE(wrong.begin());
    TEST_ASSERT_EQUAL(0x98, wrong.who_am_i());
    TEST_ASSERT_EQUAL(0, other.writes);  // nothing written to a chip it does not know

    FakeMpuBus stuck;
    stuck.sticky_refused = mpu6050::kRegConfig;  // a write that does not take
    Mpu6050 s(stuck, test_config().chip);
    TEST_ASSERT_FALSE(s.begin());

    FakeMpuBus absent;
    absent.address = 0x69;  // AD0 high: nothing answers at 0x68
    Mpu6050 a(absent, test_config().chip);
    TEST_ASSERT_FALSE(a.begin());
    TEST_ASSERT_FALSE(a.read_rate_z(&raw));
}

// Feed `ms` of a constant raw rate at 5 ms reads.
void feed(YawIntegrator& yaw, int16_t raw, uint32_t ms, uint32_t step = 5) {
    for (uint32_t t = 0; t < ms; t += step) yaw.add(raw, step);
}

void test_calibration_takes_the_bias_at_rest() {
    YawIntegrator yaw{YawConfig{}};
    const int16_t bias = kLsb;  // 1 deg/s
    feed(yaw, bias, DEFAULT_GYRO_CALIBRATION_MS - 5);
    TEST_ASSERT_FALSE(yaw.calibrated());
    feed(yaw, bias, 5);
    TEST_ASSERT_TRUE(yaw.calibrated());
    TEST_ASSERT_EQUAL(bias * 256, yaw.bias_q8());
    TEST_ASSERT_EQUAL(0, yaw.heading_cdeg());
    feed(yaw, bias, 60000);  // a minute at rest: no heading change at all
    TEST_ASSERT_EQUAL(0, yaw.heading_cdeg());
    // 90 deg/s for one second, on top of the bias: a quarter turn.
    feed(yaw, static_cast<int16_t>(bias + 90 * kLsb), 1000);
    TEST_ASSERT_EQUAL(9000, yaw.heading_cdeg());
    // Back by half a turn wraps below zero: 270 deg.
    feed(yaw, static_cast<int16_t>(bias - 90 * kLsb), 2000);
    TEST_ASSERT_EQUAL(27000, yaw.heading_cdeg());
}

void test_motion_during_calibration_restarts_it() {
    YawIntegrator yaw{YawConfig{}};
    feed(yaw, 100, 1500);
    feed(yaw, 100 + 20 * kLsb, 200);  // someone picks the robot up
    feed(yaw, 100, DEFAULT_GYRO_CALIBRATION_MS - 50);
    TEST_ASSERT_FALSE(yaw.calibrated());  // 2 s still only counts from the disturbance on
    feed(yaw, 100, 100);
    TEST_ASSERT_TRUE(yaw.calibrated());
    TEST_ASSERT_EQUAL(100 * 256, yaw.bias_q8());
}

void test_rest_windows_follow_a_wandering_bias_but_not_a_turn() {
    YawIntegrator yaw{YawConfig{}};
    feed(yaw, 0, DEFAULT_GYRO_CALIBRATION_MS);
    TEST_ASSERT_TRUE(yaw.calibrated());
    // The bias drifts to +0.1 deg/s (13 LSB): the still windows follow it.
    feed(yaw, 13, 20000);
    TEST_ASSERT_TRUE(yaw.at_rest());
    TEST_ASSERT_INT_WITHIN(64, 13 * 256, yaw.bias_q8());
    TEST_ASSERT_TRUE(yaw.rest_updates() >= 15);
    // A slow steady turn (5 deg/s) is no bias: 20 s of it is 100 degrees.
    const uint16_t before = yaw.heading_cdeg();
    const int32_t bias_before = yaw.bias_q8();
    feed(yaw, static_cast<int16_t>(13 + 5 * kLsb), 20000);
    TEST_ASSERT_FALSE(yaw.at_rest());
    TEST_ASSERT_EQUAL(bias_before, yaw.bias_q8());
    TEST_ASSERT_INT_WITHIN(5, (before + 10000) % 36000, yaw.heading_cdeg());
}

void test_gyro_heading_schedule_faults_and_flags() {
    FakeMpuBus bus;
    GyroHeading gyro(bus, test_config());
    uint32_t now = 1000;
    gyro.setup(now);
    TEST_ASSERT_TRUE(gyro.running());
    bus.set_rate(-40);  // a bias of -0.3 deg/s
    for (; now < 1000 + DEFAULT_GYRO_CALIBRATION_MS + 10; ++now) gyro.poll(now);
    // Reads at 200 Hz, one per period, not one per loop().
    TEST_ASSERT_INT_WITHIN(2, (DEFAULT_GYRO_CALIBRATION_MS + 10) / DEFAULT_GYRO_PERIOD_MS,
                           gyro.counters().reads);
    HeadingSample h = gyro.take();
    TEST_ASSERT_EQUAL(kHeadingCalibrated | kHeadingAtRest, h.flags);
    TEST_ASSERT_EQUAL(0, h.heading_cdeg);
    // A turn at 45 deg/s for 2 s.
    bus.set_rate(static_cast<int16_t>(-40 + 45 * kLsb));
    for (const uint32_t end = now + 2000; now < end; ++now) gyro.poll(now);
    bus.set_rate(-40);
    gyro.poll(now++);
    h = gyro.take();
    TEST_ASSERT_INT_WITHIN(30, 9000, h.heading_cdeg);
    TEST_ASSERT_EQUAL(kHeadingCalibrated, h.flags & ~kHeadingAtRest);
    // A failed read: flagged once, the chip set up again after the retry delay.
    bus.fail_reads_left = 1;
    for (const uint32_t end = now + 10; now < end; ++now) gyro.poll(now);
    TEST_ASSERT_FALSE(gyro.running());
    TEST_ASSERT_EQUAL(1, gyro.counters().read_failures);
    TEST_ASSERT_TRUE(gyro.take().flags & kHeadingFault);
    TEST_ASSERT_TRUE(gyro.take().flags & kHeadingFault);  // still down: still flagged
    for (const uint32_t end = now + DEFAULT_GYRO_RETRY_MS; now < end; ++now) gyro.poll(now);
    TEST_ASSERT_TRUE(gyro.running());
    h = gyro.take();
    TEST_ASSERT_EQUAL(kHeadingCalibrated, h.flags & ~kHeadingAtRest);  // the bias survives
    // A late read (a stalled loop) and a saturated one are flagged.
    gyro.poll(now += 5);
    gyro.poll(now += 5);
    gyro.take();
    bus.set_rate(INT16_MAX);
    gyro.poll(now += DEFAULT_GYRO_MAX_GAP_MS + 20);
    h = gyro.take();
    TEST_ASSERT_TRUE(h.flags & kHeadingFault);
    TEST_ASSERT_TRUE(h.flags & kHeadingSaturated);
    TEST_ASSERT_EQUAL(1, gyro.counters().gaps);
    TEST_ASSERT_EQUAL(1, gyro.counters().saturated);
    // No chip at all: setup refused, counted, retried on schedule.
    FakeMpuBus none;
    none.fail_all = true;
    GyroHeading absent(none, test_config());
    absent.setup(0);
    TEST_ASSERT_FALSE(absent.running());
    for (uint32_t t = 0; t <= 3 * DEFAULT_GYRO_RETRY_MS; ++t) absent.poll(t);
    TEST_ASSERT_EQUAL(4, absent.counters().setups_failed);
    TEST_ASSERT_EQUAL(kHeadingFault, absent.take().flags);
}

void test_an_upside_down_chip_turns_the_other_way() {
    FakeMpuBus bus;
    GyroConfig config = test_config();
    config.z_sign = -1;
    GyroHeading gyro(bus, config);
    uint32_t now = 0;
    gyro.setup(now);
    for (; now <= DEFAULT_GYRO_CALIBRATION_MS + 5; ++now) gyro.poll(now);
    TEST_ASSERT_TRUE(gyro.take().flags & kHeadingCalibrated);
    bus.set_rate(static_cast<int16_t>(90 * kLsb));  // the chip sees +90 deg/s ...
    for (const uint32_t end = now + 1000; now < end; ++now) gyro.poll(now);
    TEST_ASSERT_INT_WITHIN(30, 27000, gyro.take().heading_cdeg);  // ... the robot turned -90
    bus.set_rate(INT16_MIN);
    gyro.poll(now += DEFAULT_GYRO_PERIOD_MS);
    TEST_ASSERT_TRUE(gyro.take().flags & kHeadingSaturated);
}

HmacSha256Key test_key(uint8_t id) {
    const uint8_t master[kMasterKeySize] = {0x42};
    uint8_t key[kNodeKeySize];
    derive_node_key(master, id, key);
    return HmacSha256Key(key, sizeof key);
}

void test_heading_packet_version_3_and_version_2_unchanged() {
    const HmacSha256Key key = test_key(0);
    NodePacket p{0, kRoleTarget, 513, 0x01020304u, -60, kFlagAssociated, 0xA1B2C3D4u, 77};
    uint8_t v2[kMaxPacketSize], v3[kMaxPacketSize];
    TEST_ASSERT_EQUAL(kReadingPacketSize, encode_packet(p, key, v2));
    TEST_ASSERT_EQUAL(kLinkVersionBase, v2[0]);  // no heading: link version 2's bytes
    p.has_heading = true;
    p.heading_cdeg = 35999;
    p.heading_flags = kHeadingCalibrated | kHeadingAtRest;
    TEST_ASSERT_EQUAL(kHeadingReadingPacketSize, encode_packet(p, key, v3));
    TEST_ASSERT_EQUAL(3, v3[0]);
    TEST_ASSERT_EQUAL_MEMORY(v2 + 1, v3 + 1, 19);  // the same fields up to the counter
    NodePacket q{};
    TEST_ASSERT_TRUE(decode_packet(v3, kHeadingReadingPacketSize, &q));
    TEST_ASSERT_TRUE(q.has_heading);
    TEST_ASSERT_EQUAL(35999, q.heading_cdeg);
    TEST_ASSERT_EQUAL(kHeadingCalibrated | kHeadingAtRest, q.heading_flags);
    TEST_ASSERT_TRUE(decode_packet(v2, kReadingPacketSize, &q));
    TEST_ASSERT_FALSE(q.has_heading);
    // Wrong size for its version, either way.
    TEST_ASSERT_FALSE(decode_packet(v3, kReadingPacketSize, &q));
    TEST_ASSERT_FALSE(decode_packet(v2, kHeadingReadingPacketSize, &q));
    // The tag covers the heading: every byte, every wrong value, refused.
    for (size_t pos = 0; pos < kHeadingReadingPacketSize; ++pos) {
        for (int delta = 1; delta < 256; ++delta) {
            uint8_t bad[kMaxPacketSize];
            memcpy(bad, v3, kHeadingReadingPacketSize);
            bad[pos] = static_cast<uint8_t>(bad[pos] ^ delta);
            const bool layout = decode_packet(bad, kHeadingReadingPacketSize, &q);
            TEST_ASSERT_FALSE(layout && verify(key, bad, kHeadingReadingPacketSize));
        }
    }
    // Version 3 is a reading's layout only; a challenge or answer under it is no packet.
    uint8_t c[kMaxPacketSize];
    encode_packet(Confirm{0, 5, 7, 1234, {8, 7, 6, 5, 4, 3, 2, 1}}, key, c);
    c[0] = kLinkVersion;
    Confirm f;
    TEST_ASSERT_FALSE(decode_packet(c, kConfirmPacketSize, &f));
    TEST_ASSERT_EQUAL(0, packet_kind(c, kConfirmPacketSize));
}

void test_heading_frame_round_trip_and_range() {
    const Heading h{5, 65535, 0xFFFFFFF0u, 35999, 0x0F, 123456};
    uint8_t frame[kMaxWireFrame];
    const size_t n = encode_frame(h, frame, sizeof frame);
    FrameDecoder d;
    bool got = false;
    for (size_t i = 0; i < n; ++i) got = d.feed(frame[i]);
    TEST_ASSERT_TRUE(got);
    TEST_ASSERT_EQUAL(kMsgHeading, d.type());
    Heading back{};
    TEST_ASSERT_TRUE(d.take(&back));
    TEST_ASSERT_EQUAL(h.seq, back.seq);
    TEST_ASSERT_EQUAL(h.node_ms, back.node_ms);
    TEST_ASSERT_EQUAL(h.heading_cdeg, back.heading_cdeg);
    TEST_ASSERT_EQUAL(h.heading_flags, back.heading_flags);
    TEST_ASSERT_EQUAL(h.coord_ms, back.coord_ms);
    uint8_t body[kMaxBodySize];
    Heading over = h;
    over.heading_cdeg = kHeadingCentiDegrees;  // 360.00 deg is 0, never written as 36000
    encode_body(over, body);
    TEST_ASSERT_FALSE(decode_body(body, kHeadingBodySize, &back));
    TEST_ASSERT_FALSE(decode_body(body, kHeadingBodySize - 1, &back));
}

// ---- a gyro node and a coordinator, packets passed by hand ------------------------

class LoopbackNodeHal : public NodeHal {
public:
    uint32_t now = 0;
    uint8_t last[kMaxPacketSize];
    uint8_t last_len = 0;
    int sent = 0;
    uint32_t millis() override { return now; }
    void wifi_begin() override {}
    bool wifi_associated() override { return true; }
    int8_t wifi_rssi() override { return -58; }
    bool radio_send(const uint8_t* data, uint8_t len) override {
        memcpy(last, data, len);
        last_len = len;
        ++sent;
        return true;
    }
    uint32_t random32() override { return 0xC0DE5EEDu; }
    void led(bool) override {}
};

class LoopbackCoordinatorHal : public CoordinatorHal {
public:
    uint32_t now = 0;
    uint8_t out[1 << 16];
    size_t out_len = 0;
    uint8_t challenge[kMaxPacketSize];
    uint8_t challenge_len = 0;
    uint32_t millis() override { return now; }
    bool scan_start() override { return true; }
    int scan_poll(uint8_t*, size_t) override { return -1; }
    bool set_channel(uint8_t) override { return true; }
    bool radio_send(uint8_t, const uint8_t* data, uint8_t len) override {
        memcpy(challenge, data, len);
        challenge_len = len;
        return true;
    }
    void random_bytes(uint8_t* o, size_t len) override {
        for (size_t i = 0; i < len; ++i) o[i] = static_cast<uint8_t>(now + 7 * i);
    }
    size_t serial_writable() override { return 128; }
    size_t serial_write(const uint8_t* data, size_t len) override {
        for (size_t i = 0; i < len && out_len < sizeof out; ++i) out[out_len++] = data[i];
        return len;
    }
    int serial_read() override { return -1; }
    void led(bool) override {}
};

void test_gyro_node_through_coordinator_gives_heading_frames() {
    const uint8_t master[kMasterKeySize] = {0x33};
    NodeConfig nc{0, kRoleTarget};
    derive_node_key(master, 0, nc.node_key);
    LoopbackNodeHal nhal;
    FakeMpuBus bus;
    bus.set_rate(50);
    GyroHeading gyro(bus, test_config());
    NodeApp node(nhal, nc, &gyro);
    CoordinatorConfig cc;
    memcpy(cc.master_key, master, sizeof master);
    LoopbackCoordinatorHal chal;
    CoordinatorApp coord(chal, cc);
    coord.setup();
    node.setup();
    uint8_t node_addr[6], coord_addr[6];
    node_mac(0, node_addr);
    coordinator_mac(coord_addr);
    int sent_before = 0;
    for (uint32_t t = 0; t < 6000; ++t) {
        nhal.now = chal.now = t;
        if (t == 3000) bus.set_rate(50 + 30 * kLsb);  // 30 deg/s from 3 s on
        node.loop();
        if (nhal.sent != sent_before) {
            sent_before = nhal.sent;
            coord.on_radio_receive(node_addr, nhal.last, nhal.last_len);
        }
        coord.loop();
        if (chal.challenge_len) {
            node.on_radio_receive(coord_addr, chal.challenge, chal.challenge_len);
            chal.challenge_len = 0;
        }
    }
    // Every reading went as version 3, every one forwarded with its HEADING frame.
    FrameDecoder d;
    int readings = 0, headings = 0, calibrated = 0;
    Reading r{};
    Heading h{}, last{};
    bool paired = true;
    for (size_t i = 0; i < chal.out_len; ++i) {
        if (!d.feed(chal.out[i])) continue;
        if (d.type() == kMsgReading && d.take(&r)) ++readings;
        if (d.type() == kMsgHeading && d.take(&h)) {
            ++headings;
            paired = paired && h.seq == r.seq && h.node_ms == r.node_ms && h.coord_ms == r.coord_ms;
            if (h.heading_flags & kHeadingCalibrated) ++calibrated;
            last = h;
        }
    }
    TEST_ASSERT_EQUAL(0, d.counters().unknown_type + d.counters().malformed);
    TEST_ASSERT_TRUE(readings > 100);
    TEST_ASSERT_EQUAL(readings, headings);
    TEST_ASSERT_TRUE(paired);
    TEST_ASSERT_TRUE(calibrated > 0 && calibrated < headings);  // not before 2 s at rest
    // 30 deg/s for the last ~3 s: about 90 degrees.
    TEST_ASSERT_INT_WITHIN(200, 9000, last.heading_cdeg);
}

}  // namespace

int main() {
    UNITY_BEGIN();
    RUN_TEST(test_mpu_begin_sets_up_and_checks_every_register);
    RUN_TEST(test_calibration_takes_the_bias_at_rest);
    RUN_TEST(test_motion_during_calibration_restarts_it);
    RUN_TEST(test_rest_windows_follow_a_wandering_bias_but_not_a_turn);
    RUN_TEST(test_gyro_heading_schedule_faults_and_flags);
    RUN_TEST(test_an_upside_down_chip_turns_the_other_way);
    RUN_TEST(test_heading_packet_version_3_and_version_2_unchanged);
    RUN_TEST(test_heading_frame_round_trip_and_range);
    RUN_TEST(test_gyro_node_through_coordinator_gives_heading_frames);
    return UNITY_END();
}
