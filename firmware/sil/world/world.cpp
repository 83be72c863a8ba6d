#include "world.h"

#include <stdio.h>
#include <string.h>

#include <algorithm>
#include <sstream>

namespace {
constexpr int64_t kMs = 1000;
constexpr int64_t kBootToFirmwareUs = 300 * kMs;  // power-on to setup(): boot ROM, SDK init
constexpr int64_t kScanUs = 1500 * kMs;           // a full 13-channel scan
constexpr int64_t kNodesBootUs = -4000 * kMs;     // nodes run before the CCU opens the port
constexpr int64_t kCoordinatorBootUs = 20 * kMs;  // opening the port resets the coordinator
constexpr size_t kMaxRecorded = 20000;            // the attacker's memory, in packets

int64_t to_us(double t_s) { return static_cast<int64_t>(t_s * 1e6 + (t_s >= 0 ? 0.5 : -0.5)); }

// millis() of a device booted at boot_us whose crystal is off by ppm.
uint32_t device_millis(int64_t now_us, int64_t boot_us, int ppm) {
    const int64_t up = now_us - boot_us;
    if (up <= 0) return 0;
    return static_cast<uint32_t>(up * (1000000 + ppm) / 1000000000);
}
}  // namespace

// ---- node board -------------------------------------------------------------------

NodeBoard::NodeBoard(World& world, uint8_t node_id, int ppm, uint64_t seed)
    : world_(world), id_(node_id), ppm_(ppm), hw_rng_(seed) {}

void NodeBoard::power_on(int64_t now_us) {
    powered_ = true;
    booted_ = false;
    boot_us_ = now_us + kBootToFirmwareUs;
    associated_ = false;
    connecting_ = false;
    if (gyro_) gyro_->power_on();  // one supply: a power cycle resets the chip too
}

void NodeBoard::step(int64_t now_us) {
    now_us_ = now_us;
    if (gyro_ && powered_) gyro_->step(now_us);
    if (!powered_ || now_us < boot_us_) return;
    update_association(now_us);
    if (!firmware_) return;
    if (!booted_) {
        booted_ = true;
        firmware_->boot();
    }
    firmware_->loop();
}

// The SDK's side of association: joins a few hundred ms after wifi_begin()
// while the WAP is up, notices a vanished WAP after some lost beacons.
void NodeBoard::update_association(int64_t now_us) {
    const bool wap_ok = world_.wap_up();
    if (associated_) {
        const bool gone = !wap_ok || world_.wap_channel() != assoc_channel_;
        if (gone && now_us - world_.wap_changed_us() >= beacon_loss_us_) {
            associated_ = false;
        }
        return;
    }
    if (!connecting_) return;
    if (now_us >= connect_until_us_) {
        connecting_ = false;  // the SDK gave up; the app backs off and retries
        return;
    }
    const int64_t since = std::max(connect_from_us_, world_.wap_changed_us());
    if (wap_ok && now_us - since >= assoc_delay_us_) {
        associated_ = true;
        connecting_ = false;
        assoc_channel_ = world_.wap_channel();
    }
}

uint32_t NodeBoard::millis() const { return device_millis(now_us_, boot_us_, ppm_); }

void NodeBoard::wifi_begin() {
    connecting_ = true;
    connect_from_us_ = now_us_;
    connect_until_us_ = now_us_ + DEFAULT_CONNECT_TIMEOUT_MS * kMs;
    assoc_delay_us_ = world_.rng().between(400, 1200) * kMs;
    beacon_loss_us_ = world_.rng().between(800, 1500) * kMs;
}

int8_t NodeBoard::wifi_rssi() const {
    if (!associated_) return rssilink::kRssiFailure;
    return world_.trace().at(id_, static_cast<double>(now_us_) * 1e-6);
}

// While the SDK searches for the WAP the radio hops channels (100 ms each);
// otherwise it stays on the channel of the last association.
int NodeBoard::radio_channel(int64_t now_us) const {
    if (!associated_ && connecting_) return 1 + static_cast<int>((now_us / (100 * kMs)) % 13);
    return assoc_channel_;
}

bool NodeBoard::radio_send(const uint8_t* data, uint8_t len) {
    world_.send_uplink(*this, data, len, now_us_);
    return true;
}

// ---- coordinator board ------------------------------------------------------------

CoordinatorBoard::CoordinatorBoard(World& world, int64_t boot_us, int ppm,
                                   std::vector<FaultPlan::Stall> stalls, uint64_t seed)
    : world_(world), boot_us_(boot_us), ppm_(ppm), hw_rng_(seed), stalls_(std::move(stalls)) {}

void CoordinatorBoard::step(int64_t now_us) {
    now_us_ = now_us;
    bool stalled = false;
    for (const FaultPlan::Stall& s : stalls_) {
        stalled = stalled || (now_us >= to_us(s.from_s) && now_us < to_us(s.to_s));
    }
    if (now_us >= boot_us_ && !stalled && firmware_) {
        if (!started_) {
            started_ = true;
            firmware_->boot();
        }
        firmware_->loop();
    }
    // The UART shifts bytes out at the baud rate (10 bits a byte, 8N1).
    line_bits_ += world_.baud() / 1000;
    size_t n = 0;
    while (n < fifo_.size() && line_bits_ >= 10) {
        world_.line().uart_out(fifo_[n++], now_us);
        line_bits_ -= 10;
    }
    fifo_.erase(fifo_.begin(), fifo_.begin() + static_cast<long>(n));
    if (fifo_.empty() && line_bits_ > 10) line_bits_ = 10;  // an idle line saves nothing up
}

void CoordinatorBoard::inject_serial(const uint8_t* data, size_t len) {
    rx_.insert(rx_.end(), data, data + len);
}

uint32_t CoordinatorBoard::millis() const { return device_millis(now_us_, boot_us_, ppm_); }

bool CoordinatorBoard::scan_start() {
    scanning_ = true;
    scan_done_us_ = now_us_ + kScanUs;
    ++scans_;
    return true;
}

int CoordinatorBoard::scan_poll(uint8_t* channels, size_t cap) {
    if (!scanning_) return 0;
    if (now_us_ < scan_done_us_) return -1;
    scanning_ = false;
    if (!world_.wap_up() || cap == 0) return 0;
    channels[0] = static_cast<uint8_t>(world_.wap_channel());  // one BSSID carries the SSID
    return 1;
}

bool CoordinatorBoard::set_channel(uint8_t channel) {
    channel_ = channel;
    return channel >= 1 && channel <= 14;
}

bool CoordinatorBoard::radio_send(uint8_t node_id, const uint8_t* data, uint8_t len) {
    world_.send_downlink(node_id, data, len, now_us_);
    return true;
}

void CoordinatorBoard::random_bytes(uint8_t* out, size_t len) {
    for (size_t i = 0; i < len; ++i) out[i] = static_cast<uint8_t>(hw_rng_.next());
}

size_t CoordinatorBoard::serial_write(const uint8_t* data, size_t len) {
    const size_t room = kUartFifo - fifo_.size();
    const size_t n = len < room ? len : room;
    fifo_.insert(fifo_.end(), data, data + n);
    return n;
}

int CoordinatorBoard::serial_read() {
    if (rx_.empty()) return -1;
    const int b = rx_.front();
    rx_.erase(rx_.begin());
    return b;
}

// ---- world ------------------------------------------------------------------------

World::World(const WorldConfig& config, const RssiTrace& trace, SerialLine& line)
    : config_(config), trace_(trace), line_(line), rng_(config.seed ^ 0xA550Cull),
      radio_rng_(config.seed ^ 0x4AD10ull), control_rng_(config.seed ^ 0xC047201ull),
      attack_rng_(config.seed ^ 0xBADull), wap_channel_(config.wap_channel) {
    Rng devices(config.seed ^ 0xDE71CEull);
    for (uint8_t id : trace.node_ids()) {
        power_on_us_.push_back(kNodesBootUs + devices.between(0, 500) * kMs);
        const int ppm = static_cast<int>(devices.between(-40, 40));
        nodes_.emplace_back(new NodeBoard(*this, id, ppm, config.seed * 0x100000001B3ull + id));
        if (config.gyro.trace && config.gyro.trace->has(id) &&
            rssilink::role_for_id(id) == rssilink::kRoleTarget) {
            nodes_.back()->add_gyro(config_.gyro, config.seed * 0x9E3779B97F4A7C15ull + id);
        }
        node_mask_ |= 1u << id;
    }
    coordinator_.reset(new CoordinatorBoard(*this, kCoordinatorBootUs,
                                            static_cast<int>(devices.between(-20, 20)),
                                            config.faults.coordinator_stalls,
                                            config.seed ^ 0xC00Dull));
    reboot_done_.assign(config.faults.reboots.size(), false);
    wap_down_done_.assign(config.faults.wap_losses.size(), false);
    wap_up_done_.assign(config.faults.wap_losses.size(), false);
    request_done_.assign(config.faults.hello_requests.size(), false);
    line_.set_observer(this);
}

NodeBoard* World::board(uint8_t node_id) {
    for (auto& n : nodes_) {
        if (n->node_id() == node_id) return n.get();
    }
    return nullptr;
}

uint64_t World::reading_key(uint8_t id, uint16_t seq, uint32_t node_ms, int8_t rssi,
                            uint8_t flags) {
    return (static_cast<uint64_t>(id) << 56) ^ (static_cast<uint64_t>(seq) << 40) ^
           (static_cast<uint64_t>(node_ms) << 8) ^
           (static_cast<uint64_t>(static_cast<uint8_t>(rssi)) << 48) ^ flags;
}

// Readings draw loss, latency and duplicates from radio_rng_ exactly as before
// the handshake existed; challenges and answers draw from their own stream,
// so adding an attacker or a handshake does not move the readings' fates.
void World::queue(const InFlight& f, Rng& rng, bool reading) {
    if (rng.chance(config_.faults.radio_loss)) {
        ++(reading ? radio_.lost_random : radio_.control_lost);
        return;
    }
    InFlight g = f;
    g.at_us += rng.between(600, 1800);  // air time, retries, SDK queueing
    in_flight_.push_back(g);
    if (rng.chance(config_.faults.radio_dup)) {
        g.at_us += 1000;  // the sender missed the ack and sent it again
        in_flight_.push_back(g);
        ++radio_.duplicated;
    }
}

void World::send_uplink(NodeBoard& from, const uint8_t* data, uint8_t len, int64_t now_us) {
    InFlight f{};
    f.at_us = now_us;
    f.channel = from.radio_channel(now_us);
    f.downlink = false;
    f.node_id = from.node_id();
    f.sender = -1;
    for (size_t i = 0; i < nodes_.size(); ++i) {
        if (nodes_[i].get() == &from) f.sender = static_cast<int>(i);
    }
    rssilink::node_mac(f.node_id, f.mac);
    f.len = len < sizeof f.data ? len : sizeof f.data;
    memcpy(f.data, data, f.len);
    rssilink::NodePacket p;
    if (rssilink::decode_packet(data, len, &p)) {
        ++genuine_[reading_key(p.node_id, p.seq, p.node_ms, p.rssi_dbm, p.flags)];
        ++radio_.sent;
        queue(f, radio_rng_, true);
    } else {
        ++radio_.control_sent;
        queue(f, control_rng_, false);
    }
    // The attacker's one radio sits next to the coordinator, on its channel: it
    // records what the coordinator could hear (a reading the coordinator never
    // heard, relayed late, would be a delay within DEFAULT_MAX_READING_DELAY_MS
    // at most -- refused beyond it -- not a forgery).
    if (config_.attack.replay && recorded_uplink_.size() < kMaxRecorded &&
        f.channel == coordinator_->channel()) {
        f.at_us = now_us;
        recorded_uplink_.push_back(f);
    }
}

void World::send_downlink(uint8_t node_id, const uint8_t* data, uint8_t len, int64_t now_us) {
    InFlight f{};
    f.at_us = now_us;
    f.channel = coordinator_->channel();
    f.downlink = true;
    f.node_id = node_id;
    f.sender = -1;
    rssilink::coordinator_mac(f.mac);
    f.len = len < sizeof f.data ? len : sizeof f.data;
    memcpy(f.data, data, f.len);
    ++radio_.control_sent;
    queue(f, control_rng_, false);
    if (config_.attack.replay && recorded_downlink_.size() < kMaxRecorded) {
        recorded_downlink_.push_back(f);
    }
}

void World::deliver(int64_t now_us) {
    size_t keep = 0;
    for (size_t i = 0; i < in_flight_.size(); ++i) {
        const InFlight f = in_flight_[i];
        if (f.at_us > now_us) {
            in_flight_[keep++] = f;
            continue;
        }
        if (f.downlink) {
            NodeBoard* to = board(f.node_id);
            if (to && to->running() && to->radio_channel(now_us) == f.channel) {
                to->firmware()->radio_receive(f.mac, f.data, f.len);
                ++radio_.control_delivered;
            }
            continue;
        }
        const bool heard = coordinator_->listening(f.channel);
        rssilink::NodePacket p;
        const bool reading = rssilink::decode_packet(f.data, f.len, &p);
        if (heard) {
            coordinator_->radio_receive(f.mac, f.data, f.len);
            if (f.sender >= 0) ++(reading ? radio_.delivered : radio_.control_delivered);
        } else if (f.sender >= 0 && reading) {
            ++radio_.lost_channel;
        }
        if (f.sender >= 0) {
            NodeBoard& sender = *nodes_[static_cast<size_t>(f.sender)];
            if (sender.running()) sender.firmware()->send_done(heard);
        }
    }
    in_flight_.resize(keep);
}

// The attacker transmits on whatever channel the coordinator listens on.
void World::attack(int64_t now_us) {
    const AttackPlan& plan = config_.attack;
    if (plan.rate_hz <= 0 || now_us < 0) return;
    const int64_t period_us = static_cast<int64_t>(1e6 / plan.rate_hz);
    InFlight f{};
    f.at_us = now_us;
    f.channel = coordinator_->channel();
    f.downlink = false;
    f.sender = -1;
    if (plan.spoof && now_us >= next_spoof_us_) {
        next_spoof_us_ = now_us + period_us;
        const uint8_t id = trace_.node_ids()[attack_rng_.between(0, trace_.node_ids().size() - 1)];
        rssilink::node_mac(id, f.mac);
        f.node_id = id;
        // The best the attacker can do without the key: the node's real session
        // and a counter just ahead of it, any fields it likes, and a tag that is
        // a guess or made under a key of its own.
        rssilink::NodePacket p{id, rssilink::role_for_id(id), 0, 0, -20, rssilink::kFlagAssociated,
                               0, 0};
        for (auto it = recorded_uplink_.rbegin(); it != recorded_uplink_.rend(); ++it) {
            rssilink::NodePacket last;
            if (it->node_id == id && rssilink::decode_packet(it->data, it->len, &last)) {
                p = last;
                break;
            }
        }
        p.seq = static_cast<uint16_t>(p.seq + 1);
        p.node_ms += 50;
        p.counter += 1 + static_cast<uint32_t>(attack_rng_.between(0, 3));
        p.rssi_dbm = static_cast<int8_t>(attack_rng_.between(-90, -20));
        const int variant = static_cast<int>(attack_rng_.between(0, 9));
        uint8_t own_master[rssilink::kMasterKeySize] = {0xEE}, own_key[rssilink::kNodeKeySize];
        rssilink::derive_node_key(own_master, id, own_key);
        const rssilink::HmacSha256Key forger(own_key, sizeof own_key);
        if (variant <= 5) {  // a reading, tag made under the wrong key or guessed
            f.len = static_cast<uint8_t>(rssilink::encode_packet(p, forger, f.data));
            if (variant >= 3) {
                for (size_t k = 0; k < rssilink::kTagSize; ++k)
                    f.data[f.len - 1 - k] = static_cast<uint8_t>(attack_rng_.next());
            }
        } else if (variant == 6) {  // an answer to a challenge it never saw
            rssilink::Confirm c{id, static_cast<uint32_t>(attack_rng_.next()), 0, 0, {}};
            for (uint8_t& b : c.nonce) b = static_cast<uint8_t>(attack_rng_.next());
            f.len = static_cast<uint8_t>(rssilink::encode_packet(c, forger, f.data));
        } else if (variant == 7) {  // the version-1 payload firmware 1.x accepted
            f.len = 12;
            f.data[0] = 1;
            f.data[1] = 1;
            f.data[2] = id;
            f.data[3] = p.role;
            memset(f.data + 4, 0x11, 8);
        } else {  // from a MAC outside the allow-list
            f.mac[5] = static_cast<uint8_t>(attack_rng_.between(rssilink::kMaxNodeId + 1, 0xFD));
            f.len = static_cast<uint8_t>(rssilink::encode_packet(p, forger, f.data));
        }
        ++attack_.spoofed;
        in_flight_.push_back(f);
        in_flight_.back().at_us += attack_rng_.between(600, 1800);
    }
    if (plan.replay && now_us >= next_replay_us_ && !recorded_uplink_.empty()) {
        next_replay_us_ = now_us + period_us;
        // Half from anywhere in the recording (earlier boots too), half the
        // newest packet at least 60 ms old (just superseded by the next reading);
        // now and then a challenge back to its node.
        const size_t n = recorded_uplink_.size();
        size_t pick = static_cast<size_t>(attack_rng_.between(0, n - 1));
        if (attack_rng_.chance(0.5)) {
            pick = n;
            while (pick > 0 && recorded_uplink_[pick - 1].at_us > now_us - 60 * kMs) --pick;
            pick = pick > 0 ? pick - 1 : 0;
        }
        InFlight r = recorded_uplink_[pick];
        r.sender = -1;
        r.channel = coordinator_->channel();
        r.at_us = now_us + attack_rng_.between(600, 1800);
        in_flight_.push_back(r);
        ++attack_.replayed;
        if (!recorded_downlink_.empty() && attack_rng_.chance(0.1)) {
            InFlight d = recorded_downlink_[static_cast<size_t>(
                attack_rng_.between(0, recorded_downlink_.size() - 1))];
            NodeBoard* to = board(d.node_id);
            d.channel = to ? to->radio_channel(now_us) : d.channel;
            d.at_us = now_us + attack_rng_.between(600, 1800);
            in_flight_.push_back(d);
            ++attack_.replayed;
        }
    }
}

void World::on_frame(const std::vector<uint8_t>& clean_frame) {
    rssilink::FrameDecoder d;
    rssilink::Reading r;
    for (uint8_t b : clean_frame) {
        if (d.feed(b) && d.type() == rssilink::kMsgReading && d.take(&r)) {
            auto it = genuine_.find(reading_key(r.node_id, r.seq, r.node_ms, r.rssi_dbm, r.flags));
            if (it != genuine_.end() && it->second > 0) {
                --it->second;
            } else {
                ++attack_.accepted_forgeries;
            }
        }
    }
}

void World::apply_faults(int64_t now_us) {
    const FaultPlan& plan = config_.faults;
    for (size_t i = 0; i < plan.reboots.size(); ++i) {
        if (reboot_done_[i] || now_us < to_us(plan.reboots[i].t_s)) continue;
        reboot_done_[i] = true;
        if (NodeBoard* n = board(plan.reboots[i].node_id)) {
            n->power_on(now_us);
            ++reboots_done_;
        }
    }
    for (size_t i = 0; i < plan.wap_losses.size(); ++i) {
        const FaultPlan::WapLoss& loss = plan.wap_losses[i];
        if (!wap_down_done_[i] && now_us >= to_us(loss.from_s)) {
            wap_down_done_[i] = true;
            wap_up_ = false;
            wap_changed_us_ = now_us;
            ++wap_losses_done_;
        }
        if (wap_down_done_[i] && !wap_up_done_[i] && now_us >= to_us(loss.to_s)) {
            wap_up_done_[i] = true;
            wap_up_ = true;
            wap_changed_us_ = now_us;
            if (loss.channel_after > 0) wap_channel_ = loss.channel_after;
        }
    }
    for (size_t i = 0; i < plan.hello_requests.size(); ++i) {
        if (request_done_[i] || now_us < to_us(plan.hello_requests[i])) continue;
        request_done_[i] = true;
        uint8_t body = 0, frame[rssilink::kMaxWireFrame];
        const size_t n = rssilink::encode_frame(rssilink::kMsgHelloRequest, &body, 0, frame,
                                                sizeof frame);
        coordinator_->inject_serial(frame, n);
        ++hello_requests_done_;
    }
    // A CCU (or a stuck program) writing HELLO_REQUEST as fast as the line
    // carries it: baud / 10 bytes a second, 6 bytes a request.
    for (const FaultPlan::Flood& flood : plan.hello_floods) {
        if (now_us < to_us(flood.from_s) || now_us >= to_us(flood.to_s)) continue;
        uint8_t body = 0, frame[rssilink::kMaxWireFrame];
        const size_t n = rssilink::encode_frame(rssilink::kMsgHelloRequest, &body, 0, frame,
                                                sizeof frame);
        flood_bytes_ += config_.baud / 10.0 / 1000.0;
        while (flood_bytes_ >= static_cast<double>(n)) {
            coordinator_->inject_serial(frame, n);
            flood_bytes_ -= static_cast<double>(n);
            ++flood_requests_;
        }
    }
}

void World::run() {
    const int64_t end_us = to_us(config_.duration_s);
    for (size_t i = 0; i < nodes_.size(); ++i) nodes_[i]->power_on(power_on_us_[i]);
    for (int64_t t = kNodesBootUs; t < end_us; t += kMs) {
        now_us_ = t;
        apply_faults(t);
        attack(t);
        deliver(t);
        for (auto& n : nodes_) n->step(t);
        coordinator_->step(t);
        if (t >= 0) {
            uint8_t from_ccu[64];
            const size_t got = line_.read_host(from_ccu, sizeof from_ccu);
            if (got) coordinator_->inject_serial(from_ccu, got);
            line_.tick(t);
            if (t % (10 * kMs) == 0) line_.pace(t);
        }
    }
    line_.finish(end_us);
}

std::string World::summary_json(const std::string& firmware_json) const {
    const LineCounters& line = line_.counters();
    std::ostringstream o;
    o << "{\n  \"seed\": " << config_.seed << ",\n  \"duration_s\": " << config_.duration_s
      << ",\n  \"nodes\": [";
    for (size_t i = 0; i < nodes_.size(); ++i) o << (i ? ", " : "") << int(nodes_[i]->node_id());
    o << "],\n  \"faults\": {\"radio_loss\": " << config_.faults.radio_loss
      << ", \"radio_dup\": " << config_.faults.radio_dup
      << ", \"serial_corrupt\": " << config_.faults.serial_corrupt
      << ", \"node_reboots\": " << reboots_done_ << ", \"wap_losses\": " << wap_losses_done_
      << ", \"hello_requests\": " << hello_requests_done_ + flood_requests_
      << ", \"coordinator_stalls\": " << config_.faults.coordinator_stalls.size() << "},\n";
    o << "  \"radio\": {\"sent\": " << radio_.sent << ", \"delivered\": " << radio_.delivered
      << ", \"lost_random\": " << radio_.lost_random << ", \"lost_channel\": "
      << radio_.lost_channel << ", \"duplicated\": " << radio_.duplicated
      << ", \"control_sent\": " << radio_.control_sent << ", \"control_delivered\": "
      << radio_.control_delivered << ", \"control_lost\": " << radio_.control_lost << "},\n";
    o << "  \"attack\": {\"spoof\": " << (config_.attack.spoof ? "true" : "false")
      << ", \"replay\": " << (config_.attack.replay ? "true" : "false")
      << ", \"rate_hz\": " << config_.attack.rate_hz << ", \"spoofed\": " << attack_.spoofed
      << ", \"replayed\": " << attack_.replayed
      << ", \"accepted_forgeries\": " << attack_.accepted_forgeries << "},\n";
    if (config_.gyro.trace) {
        o << "  \"gyro\": {\"bias_dps\": " << config_.gyro.bias_dps << ", \"wander_dps\": "
          << config_.gyro.wander_dps << ", \"drift_dps_per_min\": " << config_.gyro.drift_dps_per_min
          << ", \"noise_dps\": " << config_.gyro.noise_dps
          << ", \"outages\": " << config_.gyro.outages.size() << ", \"per_node\": {";
        bool first = true;
        for (const auto& n : nodes_) {
            const SimMpu6050* g = n->gyro();
            if (!g) continue;
            o << (first ? "" : ", ") << "\"" << int(n->node_id()) << "\": {\"initial_bias_dps\": "
              << g->initial_bias_dps() << ", \"final_bias_dps\": " << g->bias_dps()
              << ", \"transfers\": " << g->transfers() << ", \"refused\": " << g->refused() << "}";
            first = false;
        }
        o << "}},\n";
    }
    o << firmware_json;
    static const char* kTypes[4] = {"reading", "hello", "status", "other"};
    o << "  \"serial\": {\"bytes\": " << line.bytes << ", \"frames\": " << line.frames
      << ", \"frames_corrupted\": " << line.frames_corrupted << ", \"usb_chunks\": "
      << line.chunks << ", \"frames_by_type\": {";
    for (int k = 0; k < 4; ++k) o << (k ? ", " : "") << "\"" << kTypes[k] << "\": " << line.frames_by_type[k];
    o << "}, \"corrupted_by_type\": {";
    for (int k = 0; k < 4; ++k) o << (k ? ", " : "") << "\"" << kTypes[k] << "\": " << line.corrupted_by_type[k];
    o << "}}\n}\n";
    return o.str();
}
