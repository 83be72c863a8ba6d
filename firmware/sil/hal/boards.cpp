#include "boards.h"

#include <string.h>

#include <sstream>

SilNode::SilNode(NodeBoard& board, const uint8_t master_key[rssilink::kMasterKeySize])
    : board_(board), config_{board.node_id(), rssilink::role_for_id(board.node_id())}, i2c_(board) {
    rssilink::derive_node_key(master_key, board.node_id(), config_.node_key);
}

void SilNode::boot() {
    app_.reset();
    gyro_.reset(board_.gyro() ? new rssilink::GyroHeading(i2c_, rssilink::GyroConfig{}) : nullptr);
    app_.reset(new rssilink::NodeApp(*this, config_, gyro_.get()));
    app_->setup();
}

SilCoordinator::SilCoordinator(CoordinatorBoard& board, uint32_t node_mask, uint32_t baud,
                               const uint8_t master_key[rssilink::kMasterKeySize])
    : board_(board) {
    config_.node_id_mask = node_mask;
    config_.baud = baud;
    memcpy(config_.master_key, master_key, rssilink::kMasterKeySize);
}

void SilCoordinator::boot() {
    app_.reset(new rssilink::CoordinatorApp(*this, config_));
    app_->setup();
}

std::string firmware_summary_json(const std::vector<std::unique_ptr<SilNode>>& nodes,
                                  const SilCoordinator& coordinator, uint32_t scans) {
    std::ostringstream o;
    uint64_t samples = 0, missed_deadlines = 0, answered = 0, refused = 0;
    for (const auto& n : nodes) {
        if (const rssilink::NodeApp* app = n->app()) {
            samples += app->counters().samples;
            missed_deadlines += app->counters().missed_deadlines;
            answered += app->counters().challenges_answered;
            refused += app->counters().challenges_refused;
        }
    }
    o << "  \"nodes_last_boot\": {\"samples\": " << samples << ", \"missed_deadlines\": "
      << missed_deadlines << ", \"challenges_answered\": " << answered
      << ", \"challenges_refused\": " << refused << "},\n";
    bool any_gyro = false;
    for (const auto& n : nodes) {
        const rssilink::GyroHeading* g = n->gyro();
        if (!g) continue;
        const rssilink::GyroCounters& c = g->counters();
        o << (any_gyro ? ", " : "  \"gyro_last_boot\": {") << "\"" << int(n->node_id())
          << "\": {\"reads\": " << c.reads << ", \"read_failures\": " << c.read_failures
          << ", \"setups_failed\": " << c.setups_failed << ", \"saturated\": " << c.saturated
          << ", \"gaps\": " << c.gaps << ", \"calibrated\": "
          << (g->yaw().calibrated() ? "true" : "false") << ", \"rest_updates\": "
          << g->yaw().rest_updates() << ", \"bias_dps\": "
          << g->yaw().bias_q8() / (256.0 * rssilink::mpu6050::kLsbPerDps) << "}";
        any_gyro = true;
    }
    if (any_gyro) o << "},\n";
    const rssilink::CoordinatorApp* app = coordinator.app();
    if (!app) {
        o << "  \"coordinator\": null,\n";
        return o.str();
    }
    const rssilink::Status& st = app->status();
    const rssilink::Health& h = app->health();
    uint64_t forwarded = 0;
    o << "  \"coordinator\": {\"channel\": " << int(app->channel()) << ", \"scans\": " << scans
      << ", \"frames_written\": " << app->frames_written() << ", \"ring_overflows\": "
      << st.ring_overflows << ", \"serial_overflows\": " << st.serial_overflows
      << ", \"rejected\": " << st.rejected << ", \"health\": {\"faults\": " << h.faults
      << ", \"unknown_mac\": " << h.unknown_mac << ", \"malformed\": " << h.malformed
      << ", \"bad_tag\": " << h.bad_tag << ", \"replayed\": " << h.replayed << ", \"stale\": " << h.stale
      << ", \"unconfirmed_dropped\": " << h.unconfirmed_dropped << ", \"challenges_sent\": "
      << h.challenges_sent << ", \"confirms_accepted\": " << h.confirms_accepted
      << ", \"hello_requests_deferred\": " << h.hello_requests_deferred << "}, \"per_node\": {";
    for (uint8_t i = 0; i < st.node_count; ++i) {
        const rssilink::NodeCounters& n = st.nodes[i];
        forwarded += n.forwarded;
        o << (i ? ", " : "") << "\"" << int(n.node_id) << "\": {\"received\": " << n.received
          << ", \"forwarded\": " << n.forwarded << ", \"dropped\": " << n.dropped
          << ", \"duplicates\": " << n.duplicates << ", \"missed\": " << n.missed << "}";
    }
    o << "}, \"readings_forwarded\": " << forwarded << "},\n";
    return o.str();
}
