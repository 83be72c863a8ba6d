// The robot's heading from a yaw-rate gyro: calibrate the rate's bias while
// the robot stands still at boot, integrate the rate minus the bias at every
// read (>= 100 Hz), and follow the bias's slow wander in every later still
// window. Fixed-point throughout (the ESP8266 has no FPU), no heap.
#pragma once
#include <stdint.h>

#include "defaults.h"
#include "mpu6050.h"
#include "schedule.h"

namespace rssilink {

// Bits of a heading's flags (docs/protocol.md, link version 3).
enum HeadingFlag : uint8_t {
    kHeadingCalibrated = 0x01,  // the bias was calibrated: the heading means something
    kHeadingAtRest = 0x02,      // the last judged window was still (the bias was updated)
    kHeadingSaturated = 0x04,   // a rate read hit the +-250 deg/s range since the last reading
    kHeadingFault = 0x08,       // the chip is not being read (down, being set up again), or
                                // a read failed or came late since the last reading: the
                                // heading may be frozen or have jumped
};

struct YawConfig {
    uint32_t calibration_ms = DEFAULT_GYRO_CALIBRATION_MS;
    uint32_t rest_window_ms = DEFAULT_GYRO_REST_WINDOW_MS;
    int32_t rest_spread_cdps = DEFAULT_GYRO_REST_SPREAD_CDPS;
    int32_t rest_rate_cdps = DEFAULT_GYRO_REST_RATE_CDPS;
    uint8_t rest_gain_shift = DEFAULT_GYRO_REST_GAIN_SHIFT;
};

// Pure arithmetic on raw rates (131 LSB per deg/s, counter-clockwise positive
// seen from above): no bus, no clock, unit-tested on the host.
class YawIntegrator {
public:
    explicit YawIntegrator(const YawConfig& config);

    // One rate read, `dt_ms` after the previous one.
    void add(int16_t raw, uint32_t dt_ms);
    bool calibrated() const { return calibrated_; }
    bool at_rest() const { return at_rest_; }
    // 0 .. 35999: counter-clockwise from the heading at the end of calibration.
    uint16_t heading_cdeg() const;
    int32_t bias_q8() const { return bias_q8_; }  // the bias, raw LSB x 256
    uint32_t rest_updates() const { return rest_updates_; }

private:
    void restart_window(int16_t raw, uint32_t dt_ms);
    void judge_window();

    YawConfig config_;
    bool calibrated_ = false;
    bool at_rest_ = false;
    int32_t bias_q8_ = 0;
    int64_t angle_ = 0;  // [0, kFullTurn): (raw LSB x 256) x ms
    uint32_t rest_updates_ = 0;
    // The current still-window candidate.
    int64_t sum_ = 0;
    uint32_t count_ = 0, span_ms_ = 0;
    int16_t min_ = 0, max_ = 0;
};

struct HeadingSample {
    uint16_t heading_cdeg;
    uint8_t flags;  // HeadingFlag
};

struct GyroConfig {
    GyroSetup chip{DEFAULT_GYRO_I2C_ADDRESS, DEFAULT_GYRO_SMPLRT_DIV, DEFAULT_GYRO_DLPF_CFG};
    uint32_t period_ms = DEFAULT_GYRO_PERIOD_MS;
    uint32_t max_gap_ms = DEFAULT_GYRO_MAX_GAP_MS;
    uint32_t retry_ms = DEFAULT_GYRO_RETRY_MS;
    int8_t z_sign = DEFAULT_GYRO_Z_SIGN;  // -1: the chip is mounted upside down
    YawConfig yaw{};
};

struct GyroCounters {
    uint32_t reads;
    uint32_t read_failures;  // each one also takes the chip down until it is set up again
    uint32_t setups_failed;  // begin() refused: no chip, a wrong chip, a write not taken
    uint32_t saturated;
    uint32_t gaps;           // reads later than max_gap_ms after the previous one
};

// The chip on its schedule: set up (again after any failure, every retry_ms),
// read every period_ms from loop(), integrate. Never blocks beyond one I2C transfer.
class GyroHeading {
public:
    GyroHeading(I2cBus& bus, const GyroConfig& config);

    void setup(uint32_t now);
    void poll(uint32_t now);
    // The heading for a reading now; clears the flags that say "since the last reading".
    HeadingSample take();
    bool running() const { return running_; }
    const YawIntegrator& yaw() const { return yaw_; }
    const GyroCounters& counters() const { return counters_; }

private:
    void try_begin(uint32_t now);

    Mpu6050 chip_;
    GyroConfig config_;
    YawIntegrator yaw_;
    PeriodicDeadline reads_;
    bool running_ = false;
    bool have_last_ = false;
    uint32_t last_read_ms_ = 0;
    uint32_t retry_at_ = 0;
    uint8_t sticky_ = 0;  // kHeadingSaturated | kHeadingFault since the last take()
    GyroCounters counters_{};
};

}  // namespace rssilink
