#include "serial_line.h"

#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "rssilink.h"

// ---- raw.bin, format 2 (docs/recording.md) ---------------------------------------

// CRC-32 as zlib computes it (reflected, polynomial 0xEDB88320), the check the host's
// reader applies to every record's header and payload.
static uint32_t crc32_zlib(const uint8_t* data, size_t len, uint32_t crc = 0) {
    crc = ~crc;
    for (size_t i = 0; i < len; ++i) {
        crc ^= data[i];
        for (int bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

bool RawFileSink::open(const std::string& path, std::string* error) {
    file_ = fopen(path.c_str(), "wb");
    if (!file_) {
        *error = "cannot write " + path;
        return false;
    }
    fwrite("RSSIRAW2", 1, 8, file_);
    return true;
}

void RawFileSink::write(double host_t_s, const uint8_t* data, size_t len) {
    // mark, length, time, kind, then the CRC-32 of those 17 bytes; the payload and its CRC
    static const uint8_t kMark[4] = {0x1E, 0x52, 0x52, 0x1F};
    uint8_t head[21];
    const uint32_t n = static_cast<uint32_t>(len);
    memcpy(head, kMark, 4);
    memcpy(head + 4, &n, 4);  // the host is little-endian (x86-64, aarch64)
    memcpy(head + 8, &host_t_s, 8);
    head[16] = 0;  // kind 0: serial bytes
    const uint32_t head_crc = crc32_zlib(head, 17);
    memcpy(head + 17, &head_crc, 4);
    const uint32_t payload_crc = crc32_zlib(data, len);
    fwrite(head, 1, sizeof head, file_);
    fwrite(data, 1, len, file_);
    fwrite(&payload_crc, 1, 4, file_);
}

void RawFileSink::close() {
    if (file_) fclose(file_);
    file_ = nullptr;
}

// ---- pseudo-terminal -----------------------------------------------------------------

static double wall_now() {
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<double>(ts.tv_sec) + ts.tv_nsec * 1e-9;
}

bool PtySink::open(double speed, std::string* error) {
    master_ = posix_openpt(O_RDWR | O_NOCTTY);
    if (master_ < 0 || grantpt(master_) != 0 || unlockpt(master_) != 0) {
        *error = "cannot open a pseudo-terminal";
        return false;
    }
    slave_path_ = ptsname(master_);
    // Hold the slave open ourselves: raw mode sticks, and writes do not fail
    // while no CCU has the port open yet.
    slave_ = ::open(slave_path_.c_str(), O_RDWR | O_NOCTTY);
    termios tio;
    if (slave_ < 0 || tcgetattr(slave_, &tio) != 0) {
        *error = "cannot configure " + slave_path_;
        return false;
    }
    cfmakeraw(&tio);
    tcsetattr(slave_, TCSANOW, &tio);
    fcntl(master_, F_SETFL, fcntl(master_, F_GETFL) | O_NONBLOCK);
    speed_ = speed > 0 ? speed : 1.0;
    wall_start_ = wall_now();
    return true;
}

bool PtySink::wait_for_open(double timeout_s) {
    ::close(slave_);
    slave_ = -1;
    const double deadline = wall_now() + timeout_s;
    bool opened = false;
    while (!opened && wall_now() < deadline) {
        pollfd p{master_, POLLIN, 0};
        if (poll(&p, 1, 20) < 0) break;
        opened = (p.revents & POLLHUP) == 0;  // a slave fd is open again: the CCU's
        if (!opened) usleep(5000);  // POLLHUP is level-triggered: poll returns at once
    }
    // Hold the slave again, as open() does: writes keep working when the CCU closes it.
    slave_ = ::open(slave_path_.c_str(), O_RDWR | O_NOCTTY);
    wall_start_ = wall_now();
    return opened && slave_ >= 0;
}

void PtySink::wait_until(double host_t_s) {
    const double wait = wall_start_ + host_t_s / speed_ - wall_now();
    if (wait > 0) {
        timespec ts{static_cast<time_t>(wait), static_cast<long>((wait - (time_t)wait) * 1e9)};
        nanosleep(&ts, nullptr);
    }
}

void PtySink::write(double host_t_s, const uint8_t* data, size_t len) {
    wait_until(host_t_s);
    size_t done = 0;
    while (done < len) {
        const ssize_t n = ::write(master_, data + done, len - done);
        if (n > 0) {
            done += static_cast<size_t>(n);
        } else {
            usleep(1000);  // the pty buffer is full: wait for the reader
        }
    }
}

size_t PtySink::read(uint8_t* out, size_t cap) {
    const ssize_t n = ::read(master_, out, cap);
    return n > 0 ? static_cast<size_t>(n) : 0;
}

void PtySink::close() {
    if (slave_ >= 0) ::close(slave_);
    if (master_ >= 0) ::close(master_);
    slave_ = master_ = -1;
}

// ---- the line and the USB bridge -----------------------------------------------------

namespace {
constexpr size_t kUsbPacket = 64;        // full-speed bulk packet
constexpr int64_t kLatencyTimerUs = 2000; // bridge flushes a partial packet after this
constexpr size_t kFlushThreshold = 32;   // ... or as soon as it holds this many bytes

int type_slot(const std::vector<uint8_t>& clean) {
    rssilink::FrameDecoder d;
    for (uint8_t b : clean) {
        if (d.feed(b)) {
            switch (d.type()) {
                case rssilink::kMsgReading: return 0;
                case rssilink::kMsgHello: return 1;
                case rssilink::kMsgStatus: return 2;
                default: return 3;
            }
        }
    }
    return 3;
}
}  // namespace

void SerialLine::uart_out(uint8_t byte, int64_t t_us) {
    ++counters_.bytes;
    frame_.push_back(byte);
    if (byte == rssilink::kDelimiter) end_frame(t_us);
}

// Frames pass the line whole (a frame is at most 257 bytes, 22 ms at 115200
// baud), so the damage can be decided per frame and counted exactly.
void SerialLine::end_frame(int64_t t_us) {
    if (frame_.size() > 1) {
        if (observer_) observer_->on_frame(frame_);
        const int slot = type_slot(frame_);
        ++counters_.frames;
        ++counters_.frames_by_type[slot];
        if (corrupt_rng_.chance(corrupt_p_)) {
            // One byte of the frame (never its delimiter) takes a wrong value
            // that is not 0x00, so the frame boundaries stay where they were.
            const size_t pos = static_cast<size_t>(corrupt_rng_.between(0, frame_.size() - 2));
            uint8_t bad;
            do {
                bad = static_cast<uint8_t>(frame_[pos] ^ corrupt_rng_.between(1, 255));
            } while (bad == 0);
            frame_[pos] = bad;
            ++counters_.frames_corrupted;
            ++counters_.corrupted_by_type[slot];
        }
    }
    if (bridge_.empty()) bridge_since_us_ = t_us;
    bridge_.insert(bridge_.end(), frame_.begin(), frame_.end());
    frame_.clear();
}

void SerialLine::tick(int64_t t_us) {
    while (!bridge_.empty() &&
           (bridge_.size() >= kFlushThreshold || t_us - bridge_since_us_ >= kLatencyTimerUs)) {
        emit_chunk(t_us, bridge_.size() < kUsbPacket ? bridge_.size() : kUsbPacket);
        bridge_since_us_ = t_us;
    }
}

void SerialLine::emit_chunk(int64_t t_us, size_t len) {
    // USB polling plus OS scheduling: 0.2-2.5 ms after the bridge sends, never
    // earlier than the previous chunk.
    double host_t = static_cast<double>(t_us) * 1e-6 + 0.0002 + 0.0023 * usb_rng_.uniform();
    if (host_t < last_host_t_) host_t = last_host_t_;
    last_host_t_ = host_t;
    ++counters_.chunks;
    if (file_) file_->write(host_t, bridge_.data(), len);
    if (pty_) pty_->write(host_t, bridge_.data(), len);
    bridge_.erase(bridge_.begin(), bridge_.begin() + static_cast<long>(len));
}

void SerialLine::finish(int64_t t_us) {
    if (!frame_.empty()) {  // an unfinished frame at the end of the run
        bridge_.insert(bridge_.end(), frame_.begin(), frame_.end());
        frame_.clear();
    }
    while (!bridge_.empty()) {
        emit_chunk(t_us, bridge_.size() < kUsbPacket ? bridge_.size() : kUsbPacket);
    }
}
