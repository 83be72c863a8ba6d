#include "gyro_heading.h"

namespace rssilink {

namespace {

// One full turn in the integrator's unit, (raw LSB x 256) x ms:
// 360 deg x 131 LSB/(deg/s) x 1000 ms/s x 256.
constexpr int64_t kFullTurn = 360LL * mpu6050::kLsbPerDps * 1000 * 256;
constexpr int64_t kPerCentiDegree = kFullTurn / 36000;  // exact: 335 360
static_assert(kFullTurn % 36000 == 0, "a centi-degree is a whole number of units");

// cdeg/s -> raw LSB (rounded), and the same in LSB x 256.
constexpr int32_t cdps_to_raw(int32_t cdps) { return (cdps * mpu6050::kLsbPerDps + 50) / 100; }
constexpr int32_t cdps_to_q8(int32_t cdps) { return cdps * mpu6050::kLsbPerDps * 256 / 100; }

}  // namespace

YawIntegrator::YawIntegrator(const YawConfig& config) : config_(config) {}

uint16_t YawIntegrator::heading_cdeg() const {
    return static_cast<uint16_t>(angle_ / kPerCentiDegree);
}

void YawIntegrator::add(int16_t raw, uint32_t dt_ms) {
    if (calibrated_) {
        angle_ += (static_cast<int64_t>(raw) * 256 - bias_q8_) * static_cast<int64_t>(dt_ms);
        angle_ %= kFullTurn;
        if (angle_ < 0) angle_ += kFullTurn;
    }
    // A read outside the window's spread ends the candidate: a new one starts here.
    const int16_t lo = count_ && min_ < raw ? min_ : raw;
    const int16_t hi = count_ && max_ > raw ? max_ : raw;
    if (count_ && hi - lo > cdps_to_raw(config_.rest_spread_cdps)) {
        at_rest_ = false;
        restart_window(raw, dt_ms);
        return;
    }
    min_ = lo;
    max_ = hi;
    sum_ += raw;
    ++count_;
    span_ms_ += dt_ms;
    if (span_ms_ >= (calibrated_ ? config_.rest_window_ms : config_.calibration_ms)) {
        judge_window();
        count_ = 0;
        sum_ = 0;
        span_ms_ = 0;
    }
}

void YawIntegrator::restart_window(int16_t raw, uint32_t dt_ms) {
    sum_ = raw;
    count_ = 1;
    span_ms_ = dt_ms;
    min_ = max_ = raw;
}

// A whole still window: at boot its mean is the bias (whatever it is: an
// MPU-6050's zero-rate offset may reach 20 deg/s); later, a mean close to the
// bias (standing, or driving straight) nudges the bias towards it, while one
// further off is a slow steady turn and left alone.
void YawIntegrator::judge_window() {
    const int32_t mean_q8 = static_cast<int32_t>(sum_ * 256 / static_cast<int64_t>(count_));
    if (!calibrated_) {
        bias_q8_ = mean_q8;
        calibrated_ = true;
        at_rest_ = true;
        angle_ = 0;
        return;
    }
    const int32_t off = mean_q8 - bias_q8_;
    at_rest_ = (off < 0 ? -off : off) <= cdps_to_q8(config_.rest_rate_cdps);
    if (at_rest_) {
        bias_q8_ += off / (1 << config_.rest_gain_shift);
        ++rest_updates_;
    }
}

static_assert(DEFAULT_GYRO_Z_SIGN == 1 || DEFAULT_GYRO_Z_SIGN == -1,
              "DEFAULT_GYRO_Z_SIGN is +1 (component side up) or -1 (upside down)");

GyroHeading::GyroHeading(I2cBus& bus, const GyroConfig& config)
    : chip_(bus, config.chip), config_(config), yaw_(config.yaw), reads_(config.period_ms) {}

void GyroHeading::setup(uint32_t now) { try_begin(now); }

void GyroHeading::try_begin(uint32_t now) {
    running_ = chip_.begin();
    have_last_ = false;
    if (running_) {
        reads_.start(now);
    } else {
        ++counters_.setups_failed;
        sticky_ |= kHeadingFault;
        retry_at_ = now + config_.retry_ms;
    }
}

void GyroHeading::poll(uint32_t now) {
    if (!running_) {
        if (reached(now, retry_at_)) try_begin(now);
        return;
    }
    if (!reads_.poll(now)) return;
    int16_t raw = 0;
    if (!chip_.read_rate_z(&raw)) {
        ++counters_.read_failures;
        sticky_ |= kHeadingFault;
        running_ = false;  // set the chip up again: it may have been reset
        retry_at_ = now + config_.retry_ms;
        return;
    }
    ++counters_.reads;
    if (raw == INT16_MAX || raw == INT16_MIN) {
        ++counters_.saturated;
        sticky_ |= kHeadingSaturated;
    }
    if (have_last_) {
        const uint32_t dt = now - last_read_ms_;
        if (dt > config_.max_gap_ms) {
            ++counters_.gaps;
            sticky_ |= kHeadingFault;
        }
        // The rate is taken as constant since the previous read. -INT16_MIN does not fit
        // an int16: an upside-down chip's saturated read is clipped (and flagged above).
        const int16_t up = config_.z_sign < 0 ? (raw == INT16_MIN ? INT16_MAX : -raw) : raw;
        yaw_.add(up, dt);
    }
    have_last_ = true;
    last_read_ms_ = now;
}

HeadingSample GyroHeading::take() {
    uint8_t flags = sticky_;
    if (!running_) flags |= kHeadingFault;  // the chip is down: the heading is not moving
    if (yaw_.calibrated()) flags |= kHeadingCalibrated;
    if (yaw_.at_rest()) flags |= kHeadingAtRest;
    sticky_ = 0;
    return {yaw_.heading_cdeg(), flags};
}

}  // namespace rssilink
