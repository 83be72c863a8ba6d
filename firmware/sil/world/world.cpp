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
const uint8_t kMacPrefix[5] = DEFAULT_MAC_PREFIX;

int64_t to_us(double t_s) { return static_cast<int64_t>(t_s * 1e6 + (t_s >= 0 ? 0.5 : -0.5)); }

// millis() of a device booted at boot_us whose crystal is off by ppm.
uint32_t device_millis(int64_t now_us, int64_t boot_us, int ppm) {
    const int64_t up = now_us - boot_us;
    if (up <= 0) return 0;
    return static_cast<uint32_t>(up * (1000000 + ppm) / 1000000000);
}
}  // namespace

// ---- node -------------------------------------------------------------------------

SimNode::SimNode(World& world, uint8_t node_id, int ppm)
    : world_(world), id_(node_id), ppm_(ppm) {}

void SimNode::boot(int64_t now_us) {
    powered_ = true;
    power_on_us_ = now_us;
    boot_us_ = now_us + kBootToFirmwareUs;
    associated_ = false;
    connecting_ = false;
    app_.reset();
    ++boots_;
}

void SimNode::step(int64_t now_us) {
    now_us_ = now_us;
    if (!powered_ || now_us < boot_us_) return;
    update_association(now_us);
    if (!app_) {
        rssilink::NodeConfig cfg{id_, rssilink::role_for_id(id_)};
        app_.reset(new rssilink::NodeApp(*this, cfg));
        app_->setup();
    }
    app_->loop();
}

// The SDK's side of association: joins a few hundred ms after wifi_begin()
// while the WAP is up, notices a vanished WAP after some lost beacons.
void SimNode::update_association(int64_t now_us) {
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

uint32_t SimNode::millis() { return device_millis(now_us_, boot_us_, ppm_); }

void SimNode::wifi_begin() {
    connecting_ = true;
    connect_from_us_ = now_us_;
    connect_until_us_ = now_us_ + DEFAULT_CONNECT_TIMEOUT_MS * kMs;
    assoc_delay_us_ = world_.rng().between(400, 1200) * kMs;
    beacon_loss_us_ = world_.rng().between(800, 1500) * kMs;
}

int8_t SimNode::wifi_rssi() {
    if (!associated_) return rssilink::kRssiFailure;
    return world_.trace().at(id_, static_cast<double>(now_us_) * 1e-6);
}

// While the SDK searches for the WAP the radio hops channels (100 ms each);
// otherwise it stays on the channel of the last association.
int SimNode::radio_channel(int64_t now_us) const {
    if (!associated_ && connecting_) return 1 + static_cast<int>((now_us / (100 * kMs)) % 13);
    return assoc_channel_;
}

bool SimNode::radio_send(const uint8_t* data, uint8_t len) {
    world_.radio_send(*this, data, len, now_us_);
    return true;
}

// ---- coordinator ------------------------------------------------------------------

SimCoordinator::SimCoordinator(World& world, uint32_t node_mask, int64_t boot_us, int ppm,
                               std::vector<FaultPlan::Stall> stalls)
    : world_(world), config_(make_config(node_mask, world.baud())), app_(*this, config_),
      boot_us_(boot_us), ppm_(ppm), stalls_(std::move(stalls)) {}

rssilink::CoordinatorConfig SimCoordinator::make_config(uint32_t node_mask, uint32_t baud) {
    rssilink::CoordinatorConfig cfg;
    cfg.node_id_mask = node_mask;
    cfg.baud = baud;
    return cfg;
}

void SimCoordinator::step(int64_t now_us) {
    now_us_ = now_us;
    bool stalled = false;
    for (const FaultPlan::Stall& s : stalls_) {
        stalled = stalled || (now_us >= to_us(s.from_s) && now_us < to_us(s.to_s));
    }
    if (now_us >= boot_us_ && !stalled) {
        if (!started_) {
            started_ = true;
            app_.setup();
        }
        app_.loop();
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

void SimCoordinator::receive(const uint8_t* mac, const uint8_t* data, uint8_t len) {
    app_.on_radio_receive(mac, data, len);  // what the ESP-NOW callback does
}

void SimCoordinator::inject_serial(const uint8_t* data, size_t len) {
    rx_.insert(rx_.end(), data, data + len);
}

uint32_t SimCoordinator::millis() { return device_millis(now_us_, boot_us_, ppm_); }

void SimCoordinator::scan_start() {
    scanning_ = true;
    scan_done_us_ = now_us_ + kScanUs;
    ++scans_;
}

int SimCoordinator::scan_poll() {
    if (!scanning_) return 0;
    if (now_us_ < scan_done_us_) return -1;
    scanning_ = false;
    return world_.wap_up() ? world_.wap_channel() : 0;
}

size_t SimCoordinator::serial_write(const uint8_t* data, size_t len) {
    const size_t room = kUartFifo - fifo_.size();
    const size_t n = len < room ? len : room;
    fifo_.insert(fifo_.end(), data, data + n);
    return n;
}

int SimCoordinator::serial_read() {
    if (rx_.empty()) return -1;
    const int b = rx_.front();
    rx_.erase(rx_.begin());
    return b;
}

// ---- world ------------------------------------------------------------------------

World::World(const WorldConfig& config, const RssiTrace& trace, SerialLine& line)
    : config_(config), trace_(trace), line_(line), rng_(config.seed ^ 0xA550Cull),
      radio_rng_(config.seed ^ 0x4AD10ull), wap_channel_(config.wap_channel) {
    Rng devices(config.seed ^ 0xDE71CEull);
    uint32_t mask = 0;
    for (uint8_t id : trace.node_ids()) {
        power_on_us_.push_back(kNodesBootUs + devices.between(0, 500) * kMs);
        nodes_.emplace_back(new SimNode(*this, id, static_cast<int>(devices.between(-40, 40))));
        mask |= 1u << id;
    }
    coordinator_.reset(new SimCoordinator(*this, mask, kCoordinatorBootUs,
                                          static_cast<int>(devices.between(-20, 20)),
                                          config.faults.coordinator_stalls));
    reboot_done_.assign(config.faults.reboots.size(), false);
    wap_down_done_.assign(config.faults.wap_losses.size(), false);
    wap_up_done_.assign(config.faults.wap_losses.size(), false);
    request_done_.assign(config.faults.hello_requests.size(), false);
}

void World::radio_send(SimNode& from, const uint8_t* data, uint8_t len, int64_t now_us) {
    ++radio_.sent;
    if (radio_rng_.chance(config_.faults.radio_loss)) {
        ++radio_.lost_random;
        return;
    }
    InFlight f{};
    f.at_us = now_us + radio_rng_.between(600, 1800);  // air time, retries, SDK queueing
    f.channel = from.radio_channel(now_us);
    f.node_id = from.node_id();
    f.len = len;
    memcpy(f.data, data, len < sizeof f.data ? len : sizeof f.data);
    in_flight_.push_back(f);
    if (radio_rng_.chance(config_.faults.radio_dup)) {
        f.at_us += 1000;  // the sender missed the ack and sent it again
        in_flight_.push_back(f);
        ++radio_.duplicated;
    }
}

void World::deliver(int64_t now_us) {
    size_t keep = 0;
    for (size_t i = 0; i < in_flight_.size(); ++i) {
        const InFlight& f = in_flight_[i];
        if (f.at_us > now_us) {
            in_flight_[keep++] = f;
            continue;
        }
        SimNode* sender = nullptr;
        for (auto& n : nodes_) {
            if (n->node_id() == f.node_id) sender = n.get();
        }
        const bool heard = coordinator_->listening(f.channel);
        if (heard) {
            uint8_t mac[6];
            memcpy(mac, kMacPrefix, 5);
            mac[5] = f.node_id;
            coordinator_->receive(mac, f.data, f.len);
            ++radio_.delivered;
        } else {
            ++radio_.lost_channel;
        }
        if (sender && sender->app()) sender->app()->on_send_done(heard);
    }
    in_flight_.resize(keep);
}

void World::apply_faults(int64_t now_us) {
    const FaultPlan& plan = config_.faults;
    for (size_t i = 0; i < plan.reboots.size(); ++i) {
        if (reboot_done_[i] || now_us < to_us(plan.reboots[i].t_s)) continue;
        reboot_done_[i] = true;
        for (auto& n : nodes_) {
            if (n->node_id() == plan.reboots[i].node_id) {
                n->boot(now_us);
                ++reboots_done_;
            }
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
}

std::string World::run() {
    const int64_t end_us = to_us(config_.duration_s);
    for (size_t i = 0; i < nodes_.size(); ++i) nodes_[i]->boot(power_on_us_[i]);
    for (int64_t t = kNodesBootUs; t < end_us; t += kMs) {
        apply_faults(t);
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
    return summary_json();
}

std::string World::summary_json() const {
    const rssilink::Status& st = coordinator_->app().status();
    const LineCounters& line = line_.counters();
    std::ostringstream o;
    o << "{\n  \"seed\": " << config_.seed << ",\n  \"duration_s\": " << config_.duration_s
      << ",\n  \"nodes\": [";
    for (size_t i = 0; i < nodes_.size(); ++i) o << (i ? ", " : "") << int(nodes_[i]->node_id());
    uint64_t samples = 0, missed_deadlines = 0;
    for (const auto& n : nodes_) {
        if (n->app()) {
            samples += n->app()->counters().samples;
            missed_deadlines += n->app()->counters().missed_deadlines;
        }
    }
    o << "],\n  \"faults\": {\"radio_loss\": " << config_.faults.radio_loss
      << ", \"radio_dup\": " << config_.faults.radio_dup
      << ", \"serial_corrupt\": " << config_.faults.serial_corrupt
      << ", \"node_reboots\": " << reboots_done_ << ", \"wap_losses\": " << wap_losses_done_
      << ", \"hello_requests\": " << hello_requests_done_
      << ", \"coordinator_stalls\": " << config_.faults.coordinator_stalls.size() << "},\n";
    o << "  \"radio\": {\"sent\": " << radio_.sent << ", \"delivered\": " << radio_.delivered
      << ", \"lost_random\": " << radio_.lost_random << ", \"lost_channel\": "
      << radio_.lost_channel << ", \"duplicated\": " << radio_.duplicated << "},\n";
    o << "  \"nodes_last_boot\": {\"samples\": " << samples << ", \"missed_deadlines\": "
      << missed_deadlines << "},\n";
    uint64_t forwarded = 0;
    o << "  \"coordinator\": {\"channel\": " << int(coordinator_->app().channel())
      << ", \"scans\": " << coordinator_->scans() << ", \"frames_written\": "
      << coordinator_->app().frames_written() << ", \"ring_overflows\": " << st.ring_overflows
      << ", \"serial_overflows\": " << st.serial_overflows << ", \"rejected\": " << st.rejected
      << ", \"per_node\": {";
    for (uint8_t i = 0; i < st.node_count; ++i) {
        const rssilink::NodeCounters& n = st.nodes[i];
        forwarded += n.forwarded;
        o << (i ? ", " : "") << "\"" << int(n.node_id) << "\": {\"received\": " << n.received
          << ", \"forwarded\": " << n.forwarded << ", \"dropped\": " << n.dropped
          << ", \"duplicates\": " << n.duplicates << ", \"missed\": " << n.missed << "}";
    }
    o << "}, \"readings_forwarded\": " << forwarded << "},\n";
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
