// A simulated MPU-6050 on a target node's board: its registers as the I2C bus
// sees them, and a yaw-rate sensor that reports the robot's true turn rate
// (from a heading trace) plus a bias, the bias's slow wander and white noise.
#pragma once
#include <stdint.h>

#include <map>
#include <string>
#include <vector>

#include "rng.h"

// Per-node true headings: `t_s,node_id,heading_deg` (header line required),
// linear between rows, in continuous degrees, never wrapped: 370 is 10 degrees
// after a full turn, and a half turn between two rows has one direction.
class HeadingTrace {
public:
    bool load(const std::string& path, std::string* error);
    bool has(uint8_t node_id) const { return rows_.count(node_id) != 0; }
    std::vector<uint8_t> node_ids() const;
    // Continuous heading in degrees at t_s (the first value before the trace, the last after).
    double at(uint8_t node_id, double t_s) const;

private:
    struct Row {
        double t_s, deg;
    };
    std::map<uint8_t, std::vector<Row>> rows_;
};

struct GyroPlan {
    const HeadingTrace* trace = nullptr;  // null: no node has a gyro
    double bias_dps = 1.0;     // initial bias magnitude, sign drawn per node
    double wander_dps = 0.01;  // the bias's random walk: its std after one minute
    double drift_dps_per_min = 0.0;  // a steady ramp of the bias on top (deg/s per minute)
    double noise_dps = 0.05;   // white noise per sample (RMS)
    struct Outage {
        double from_s, to_s;  // the bus does not answer (a loose wire)
    };
    std::vector<Outage> outages;
};

class SimMpu6050 {
public:
    static constexpr uint8_t kAddress = 0x68;

    SimMpu6050(const GyroPlan& plan, uint8_t node_id, uint64_t seed);
    void power_on();  // registers to their reset values: asleep
    void step(int64_t now_us);
    bool write_register(uint8_t address, uint8_t reg, uint8_t value);
    bool read_registers(uint8_t address, uint8_t reg, uint8_t* out, size_t len);

    double bias_dps() const { return bias_dps_; }
    double initial_bias_dps() const { return initial_bias_dps_; }
    uint64_t transfers() const { return transfers_; }
    uint64_t refused() const { return refused_; }

private:
    double gaussian();
    bool answering() const;

    const GyroPlan& plan_;
    uint8_t node_id_;
    Rng rng_;
    uint8_t regs_[128] = {};
    int64_t now_us_ = 0;
    int64_t next_sample_us_ = 0;
    int64_t next_wander_us_ = 0;
    double initial_bias_dps_ = 0.0, bias_dps_ = 0.0;
    uint64_t transfers_ = 0, refused_ = 0;
};
