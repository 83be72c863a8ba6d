// The wire from the coordinator's UART to the CCU: optional byte corruption on
// the line, a USB-serial bridge that hands the host bytes in chunks with a
// little latency, and the sinks (raw.bin file, pseudo-terminal).
#pragma once
#include <stdint.h>
#include <stdio.h>

#include <string>
#include <vector>

#include "rng.h"

class RawFileSink {
public:
    bool open(const std::string& path, std::string* error);
    void write(double host_t_s, const uint8_t* data, size_t len);
    void close();

private:
    FILE* file_ = nullptr;
};

class PtySink {
public:
    // Opens a pseudo-terminal pair in raw mode; slave_path() names it.
    bool open(double speed, std::string* error);
    const std::string& slave_path() const { return slave_path_; }
    // Blocks until another process opens the slave (at most timeout_s wall seconds;
    // false if none did), then starts the wall clock the writes are paced on. Linux
    // tells the master so: with no slave fd open it polls POLLHUP (as socat's
    // wait-slave relies on), so our own slave fd is closed while we wait.
    bool wait_for_open(double timeout_s);
    // Writes at wall time start + host_t_s / speed (blocking: a slow reader
    // slows the simulation rather than losing bytes).
    void write(double host_t_s, const uint8_t* data, size_t len);
    // Bytes the CCU wrote to the port (non-blocking).
    size_t read(uint8_t* out, size_t cap);
    void wait_until(double host_t_s);
    void close();

private:
    int master_ = -1, slave_ = -1;
    double speed_ = 1.0;
    double wall_start_ = 0.0;
    std::string slave_path_;
};

// Sees every frame the coordinator's UART sends, before the line can damage it.
class FrameObserver {
public:
    virtual void on_frame(const std::vector<uint8_t>& clean_frame) = 0;

protected:
    ~FrameObserver() = default;
};

struct LineCounters {
    uint64_t bytes = 0, frames = 0, frames_corrupted = 0, chunks = 0;
    uint64_t frames_by_type[4] = {0, 0, 0, 0};     // reading, hello, status, other
    uint64_t corrupted_by_type[4] = {0, 0, 0, 0};
};

class SerialLine {
public:
    SerialLine(uint64_t seed, double corrupt_p) : corrupt_rng_(seed ^ 0x5E71A1ull),
        usb_rng_(seed ^ 0x05Bull), corrupt_p_(corrupt_p) {}

    void add_file(RawFileSink* sink) { file_ = sink; }
    void add_pty(PtySink* pty) { pty_ = pty; }
    void set_observer(FrameObserver* observer) { observer_ = observer; }

    // One byte leaves the UART at true time t_us (microseconds since port open).
    void uart_out(uint8_t byte, int64_t t_us);
    // Called every simulated millisecond: the bridge may pass a chunk to the host.
    void tick(int64_t t_us);
    void finish(int64_t t_us);
    size_t read_host(uint8_t* out, size_t cap) { return pty_ ? pty_->read(out, cap) : 0; }
    void pace(int64_t t_us) {
        if (pty_) pty_->wait_until(static_cast<double>(t_us) * 1e-6);
    }
    const LineCounters& counters() const { return counters_; }

private:
    void end_frame(int64_t t_us);
    void emit_chunk(int64_t t_us, size_t len);

    Rng corrupt_rng_, usb_rng_;
    double corrupt_p_;
    std::vector<uint8_t> frame_;    // bytes of the frame on the line so far
    std::vector<uint8_t> bridge_;   // bytes in the USB bridge, not yet sent to the host
    int64_t bridge_since_us_ = 0;   // when the oldest bridge byte arrived
    double last_host_t_ = 0.0;
    RawFileSink* file_ = nullptr;
    PtySink* pty_ = nullptr;
    FrameObserver* observer_ = nullptr;
    LineCounters counters_;
};
