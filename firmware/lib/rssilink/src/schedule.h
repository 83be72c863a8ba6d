// Timing helpers on a wrapping 32-bit millisecond clock.
#pragma once
#include <stdint.h>

namespace rssilink {

// True when `now` is at or after `deadline`, correct across the 49.7-day wrap.
inline bool reached(uint32_t now, uint32_t deadline) {
    return static_cast<int32_t>(now - deadline) >= 0;
}

// Drift-free periodic deadlines: next = previous + period, never now + period,
// so loop() latency does not accumulate into the sampling rate.
class PeriodicDeadline {
public:
    explicit PeriodicDeadline(uint32_t period_ms) : period_(period_ms) {}

    void start(uint32_t first_deadline) { next_ = first_deadline; }

    // 0 while the next deadline lies ahead; otherwise how many deadlines have
    // passed (1 = on time, more = some were missed), and the schedule moves past them.
    uint32_t poll(uint32_t now) {
        if (!reached(now, next_)) return 0;
        const uint32_t passed = (now - next_) / period_ + 1;
        next_ += passed * period_;
        return passed;
    }

    uint32_t next() const { return next_; }
    uint32_t period() const { return period_; }

private:
    uint32_t period_;
    uint32_t next_ = 0;
};

// Exponential backoff with a cap and up to 25 % deterministic jitter, so nodes
// that lost the WAP together do not all retry in the same millisecond.
class Backoff {
public:
    Backoff(uint32_t base_ms, uint32_t max_ms, uint32_t seed)
        : base_(base_ms), max_(max_ms), delay_(base_ms), rng_(seed | 1u) {}

    void reset() { delay_ = base_; }

    // The wait before the next attempt; doubles the one after it.
    uint32_t next_delay() {
        const uint32_t d = delay_;
        delay_ = (delay_ >= max_ / 2) ? max_ : delay_ * 2;
        return d + jitter(d / 4);
    }

private:
    uint32_t jitter(uint32_t span) {
        rng_ ^= rng_ << 13;  // xorshift32
        rng_ ^= rng_ >> 17;
        rng_ ^= rng_ << 5;
        return span ? rng_ % (span + 1) : 0;
    }

    uint32_t base_, max_, delay_, rng_;
};

}  // namespace rssilink
