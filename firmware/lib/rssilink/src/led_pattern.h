// Status LED patterns shared by the roles.
#pragma once
#include <stdint.h>

#include "defaults.h"

namespace rssilink {

// Two 80 ms flashes at the start of every fault period: "an SDK call failed"
// (the coordinator also reports which in HEALTH.faults).
inline bool fault_pattern(uint32_t now, uint32_t period_ms = DEFAULT_LED_FAULT_PERIOD_MS) {
    const uint32_t phase = now % period_ms;
    return phase < 80u || (phase >= 200u && phase < 280u);
}

}  // namespace rssilink
