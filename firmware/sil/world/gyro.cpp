#include "gyro.h"

#include <math.h>
#include <stdio.h>

#include <algorithm>
#include <fstream>
#include <sstream>

// ---- heading trace ----------------------------------------------------------------

bool HeadingTrace::load(const std::string& path, std::string* error) {
    std::ifstream in(path);
    if (!in) {
        *error = path + ": cannot open";
        return false;
    }
    std::string line;
    if (!std::getline(in, line) || line.rfind("t_s,node_id,heading_deg", 0) != 0) {
        *error = path + ": line 1: expected the header t_s,node_id,heading_deg";
        return false;
    }
    for (int n = 2; std::getline(in, line); ++n) {
        if (line.empty()) continue;
        double t = 0, deg = 0;
        unsigned id = 0;
        char extra = 0;
        if (sscanf(line.c_str(), "%lf,%u,%lf%c", &t, &id, &deg, &extra) != 3 || id > 31 ||
            !std::isfinite(t) || !std::isfinite(deg)) {
            *error = path + ": line " + std::to_string(n) + ": expected t_s,node_id,heading_deg";
            return false;
        }
        std::vector<Row>& rows = rows_[static_cast<uint8_t>(id)];
        if (!rows.empty() && t < rows.back().t_s) {
            *error = path + ": line " + std::to_string(n) + ": time goes backwards";
            return false;
        }
        rows.push_back({t, deg});
    }
    if (rows_.empty()) {
        *error = path + ": no rows";
        return false;
    }
    return true;
}

std::vector<uint8_t> HeadingTrace::node_ids() const {
    std::vector<uint8_t> ids;
    for (const auto& kv : rows_) ids.push_back(kv.first);
    return ids;
}

double HeadingTrace::at(uint8_t node_id, double t_s) const {
    const auto it = rows_.find(node_id);
    if (it == rows_.end()) return 0.0;
    const std::vector<Row>& r = it->second;
    if (t_s <= r.front().t_s) return r.front().deg;
    if (t_s >= r.back().t_s) return r.back().deg;
    const auto hi = std::upper_bound(r.begin(), r.end(), t_s,
                                     [](double t, const Row& row) { return t < row.t_s; });
    const Row& b = *hi;
    const Row& a = *(hi - 1);
    return b.t_s > a.t_s ? a.deg + (b.deg - a.deg) * (t_s - a.t_s) / (b.t_s - a.t_s) : b.deg;
}

// ---- the chip ---------------------------------------------------------------------

namespace {
constexpr uint8_t kRegSmplrtDiv = 0x19;
constexpr uint8_t kRegGyroZoutH = 0x47;
constexpr uint8_t kRegPwrMgmt1 = 0x6B;
constexpr uint8_t kRegWhoAmI = 0x75;
constexpr uint8_t kSleep = 0x40;
constexpr double kLsbPerDps = 131.0;  // GYRO_CONFIG FS_SEL 0; the firmware sets it
}  // namespace

SimMpu6050::SimMpu6050(const GyroPlan& plan, uint8_t node_id, uint64_t seed)
    : plan_(plan), node_id_(node_id), rng_(seed) {
    initial_bias_dps_ = (rng_.uniform() < 0.5 ? -1.0 : 1.0) * plan.bias_dps;
    bias_dps_ = initial_bias_dps_;
    power_on();
}

void SimMpu6050::power_on() {
    for (uint8_t& r : regs_) r = 0;
    regs_[kRegWhoAmI] = 0x68;
    regs_[kRegPwrMgmt1] = kSleep;
}

double SimMpu6050::gaussian() {
    const double u1 = std::max(rng_.uniform(), 1e-300), u2 = rng_.uniform();
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

bool SimMpu6050::answering() const {
    const double t = static_cast<double>(now_us_) * 1e-6;
    for (const GyroPlan::Outage& o : plan_.outages) {
        if (t >= o.from_s && t < o.to_s) return false;
    }
    return true;
}

// Every sample period (1 kHz / (1 + SMPLRT_DIV)) the chip latches the mean true
// rate over that period (what its low-pass filter passes of a robot's turns),
// plus the bias and the noise, quantised to the 16-bit register.
void SimMpu6050::step(int64_t now_us) {
    now_us_ = now_us;
    while (now_us >= next_wander_us_) {  // a random walk in 1 s steps
        bias_dps_ += plan_.wander_dps / sqrt(60.0) * gaussian() + plan_.drift_dps_per_min / 60.0;
        next_wander_us_ += 1000000;
    }
    if (regs_[kRegPwrMgmt1] & kSleep) {
        next_sample_us_ = now_us;
        return;
    }
    if (now_us < next_sample_us_) return;
    const int64_t period_us = 1000 * (1 + static_cast<int64_t>(regs_[kRegSmplrtDiv]));
    next_sample_us_ = now_us + period_us;
    const double t = static_cast<double>(now_us) * 1e-6, dt = static_cast<double>(period_us) * 1e-6;
    const double rate = (plan_.trace->at(node_id_, t) - plan_.trace->at(node_id_, t - dt)) / dt;
    const double raw = std::round((rate + bias_dps_ + plan_.noise_dps * gaussian()) * kLsbPerDps);
    const int16_t v = static_cast<int16_t>(std::max(-32768.0, std::min(32767.0, raw)));
    regs_[kRegGyroZoutH] = static_cast<uint8_t>(static_cast<uint16_t>(v) >> 8);
    regs_[kRegGyroZoutH + 1] = static_cast<uint8_t>(v & 0xFF);
}

bool SimMpu6050::write_register(uint8_t address, uint8_t reg, uint8_t value) {
    ++transfers_;
    if (address != kAddress || !answering() || reg >= sizeof regs_ || reg == kRegWhoAmI) {
        ++refused_;
        return false;
    }
    regs_[reg] = value;
    return true;
}

bool SimMpu6050::read_registers(uint8_t address, uint8_t reg, uint8_t* out, size_t len) {
    ++transfers_;
    if (address != kAddress || !answering() || reg + len > sizeof regs_) {
        ++refused_;
        return false;
    }
    for (size_t i = 0; i < len; ++i) out[i] = regs_[reg + i];
    return true;
}
