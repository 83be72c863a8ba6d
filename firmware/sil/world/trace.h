// Per-node RSSI traces: the value WiFi.RSSI() returns from each t_s on.
#pragma once
#include <stdint.h>

#include <map>
#include <string>
#include <vector>

class RssiTrace {
public:
    // Reads `t_s,node_id,rssi_dbm` (header line required). Returns false and
    // sets *error (one line) on a malformed file.
    bool load(const std::string& path, std::string* error);

    std::vector<uint8_t> node_ids() const;
    double end_s() const { return end_s_; }
    // The node's value at time t_s (its first value before the trace starts).
    int8_t at(uint8_t node_id, double t_s) const;

private:
    struct Step {
        double t_s;
        int8_t rssi;
    };
    std::map<uint8_t, std::vector<Step>> steps_;
    double end_s_ = 0.0;
};
