#include "trace.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

bool RssiTrace::load(const std::string& path, std::string* error) {
    std::ifstream in(path);
    if (!in) {
        *error = "cannot open trace " + path;
        return false;
    }
    std::string line;
    std::getline(in, line);
    if (line.rfind("t_s,node_id,rssi_dbm", 0) != 0) {
        *error = path + ": first line must be the header t_s,node_id,rssi_dbm";
        return false;
    }
    int lineno = 1;
    while (std::getline(in, line)) {
        ++lineno;
        if (line.empty() || line == "\r") continue;
        double t = 0;
        int id = 0, rssi = 0;
        char extra = 0;
        if (std::sscanf(line.c_str(), "%lf,%d,%d%c", &t, &id, &rssi, &extra) < 3 || id < 0 ||
            id > 31 || rssi < -128 || rssi > 127) {
            *error = path + ":" + std::to_string(lineno) + ": not t_s,node_id,rssi_dbm: " + line;
            return false;
        }
        steps_[static_cast<uint8_t>(id)].push_back({t, static_cast<int8_t>(rssi)});
        end_s_ = std::max(end_s_, t);
    }
    if (steps_.empty()) {
        *error = path + ": no rows";
        return false;
    }
    for (auto& kv : steps_) {
        std::stable_sort(kv.second.begin(), kv.second.end(),
                         [](const Step& a, const Step& b) { return a.t_s < b.t_s; });
    }
    return true;
}

std::vector<uint8_t> RssiTrace::node_ids() const {
    std::vector<uint8_t> ids;
    for (const auto& kv : steps_) ids.push_back(kv.first);
    return ids;
}

int8_t RssiTrace::at(uint8_t node_id, double t_s) const {
    const auto it = steps_.find(node_id);
    if (it == steps_.end()) return 31;
    const auto& v = it->second;
    auto pos = std::upper_bound(v.begin(), v.end(), t_s,
                                [](double t, const Step& s) { return t < s.t_s; });
    if (pos == v.begin()) return v.front().rssi;
    return std::prev(pos)->rssi;
}
