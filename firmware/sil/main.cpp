// rssi_sil: the node and coordinator firmware, compiled for the host and run
// in simulated time against a simulated WAP, radio and USB-serial line.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <string>

#include "boards.h"
#include "serial_line.h"
#include "trace.h"
#include "world.h"

namespace {

const char kUsage[] =
    "usage: rssi_sil --trace FILE [--out RAW] [--pty] [options]\n"
    "\n"
    "Runs the real node and coordinator sources (firmware/lib/rssilink) for every node in\n"
    "the trace plus one coordinator, in simulated time, and writes the coordinator's serial\n"
    "bytes as a raw.bin recording (docs/recording.md) and/or to a pseudo-terminal.\n"
    "\n"
    "  --trace FILE          CSV t_s,node_id,rssi_dbm: what WiFi.RSSI() returns from t_s on\n"
    "                        (node ids 1-4 are references, every other id a target)\n"
    "  --out FILE            write a raw.bin recording (host time = simulated time + USB latency)\n"
    "  --pty                 also serve the bytes on a pseudo-terminal, paced in real time; its\n"
    "                        path is printed on stdout as 'pty: /dev/pts/N'\n"
    "  --speed X             pty pacing: X times real time (default 1)\n"
    "  --linger S            keep the pty open S wall seconds after the run (default 1)\n"
    "  --wait-open S         start the run only once a CCU has opened the pty (fail after S\n"
    "                        wall seconds without one); prints 'opened' on stdout then\n"
    "  --duration S          simulated seconds after the CCU opens the port (default: trace end)\n"
    "  --seed N              random seed; same seed and options, same bytes (default 1)\n"
    "  --wap-channel N       the WAP's WiFi channel (default 6 = DEFAULT_WIFI_CHANNEL)\n"
    "  --baud N              coordinator serial baud rate (default 115200)\n"
    "faults (each is counted in the summary):\n"
    "  --radio-loss P        lose each ESP-NOW frame with probability P\n"
    "  --radio-dup P         deliver an ESP-NOW frame twice with probability P\n"
    "  --node-reboot ID@T    power-cycle node ID at T seconds (repeatable)\n"
    "  --wap-loss T0:T1[:CH] the WAP is off from T0 to T1 s, back on channel CH (repeatable)\n"
    "  --serial-corrupt P    damage one byte (never into 0x00) of a serial frame with probability P\n"
    "  --hello-request T     the CCU sends HELLO_REQUEST at T seconds (repeatable)\n"
    "  --hello-flood T0:T1   the CCU sends HELLO_REQUESTs back to back at the line's rate\n"
    "                        from T0 to T1 s (repeatable)\n"
    "  --coord-stall T0:T1   the coordinator's loop() is held up from T0 to T1 s while ESP-NOW\n"
    "                        callbacks still arrive: its receive ring overflows (repeatable)\n"
    "an attacker with a radio on the coordinator's channel (counted under \"attack\"; a READING\n"
    "on the serial line that no node sent is an accepted forgery):\n"
    "  --attack spoof        packets from the nodes' MACs with real sessions and counters but\n"
    "                        no key; forged answers; version-1 payloads; unknown MACs\n"
    "  --attack replay       every packet on the air recorded and played back, soon after and\n"
    "                        from long ago (across reboots); challenges back to the nodes\n"
    "  --attack-rate HZ      attacker frames per second, per mode (default 200)\n"
    "a gyro (MPU-6050) on target nodes, as the WITH_GYRO firmware has (counted under \"gyro\"):\n"
    "  --gyro FILE           CSV t_s,node_id,heading_deg: each listed target's true heading,\n"
    "                        linear between rows, in continuous degrees (never wrapped); its\n"
    "                        node then sends link-version-3 readings\n"
    "  --gyro-bias DPS       initial rate bias magnitude, sign drawn per node (default 1)\n"
    "  --gyro-wander DPS     the bias's random walk: its std after one minute (default 0.01)\n"
    "  --gyro-drift DPM      a steady ramp of the bias on top, deg/s per minute (default 0)\n"
    "  --gyro-noise DPS      white noise per sample, RMS (default 0.05)\n"
    "  --gyro-outage T0:T1   the gyro does not answer on I2C from T0 to T1 s (repeatable)\n"
    "  --summary-json FILE   write the run's counters as JSON (also printed on stderr)\n";

[[noreturn]] void fail(const std::string& message) {
    fprintf(stderr, "rssi_sil: %s\n", message.c_str());
    exit(2);
}

double parse_number(const char* text, const char* option) {
    char* end = nullptr;
    const double v = strtod(text, &end);
    if (end == text || *end != '\0') fail(std::string(option) + ": not a number: " + text);
    return v;
}

double parse_probability(const char* text, const char* option) {
    const double p = parse_number(text, option);
    if (p < 0.0 || p > 1.0) fail(std::string(option) + ": probability must be in [0, 1]");
    return p;
}

FaultPlan::Reboot parse_reboot(const char* text) {
    unsigned id = 0;
    double t = 0;
    char extra = 0;
    if (sscanf(text, "%u@%lf%c", &id, &t, &extra) != 2 || id > 31)
        fail(std::string("--node-reboot: expected ID@T, got ") + text);
    return {static_cast<uint8_t>(id), t};
}

FaultPlan::WapLoss parse_wap_loss(const char* text) {
    double a = 0, b = 0;
    int ch = 0;
    char extra = 0;
    const int n = sscanf(text, "%lf:%lf:%d%c", &a, &b, &ch, &extra);
    if ((n != 2 && n != 3) || b <= a || ch < 0 || ch > 14)
        fail(std::string("--wap-loss: expected T0:T1[:CH] with T0 < T1, got ") + text);
    return {a, b, n == 3 ? ch : 0};
}

FaultPlan::Stall parse_stall(const char* text, const char* option = "--coord-stall") {
    double a = 0, b = 0;
    char extra = 0;
    if (sscanf(text, "%lf:%lf%c", &a, &b, &extra) != 2 || b <= a)
        fail(std::string(option) + ": expected T0:T1 with T0 < T1, got " + text);
    return {a, b};
}

}  // namespace

int main(int argc, char** argv) {
    WorldConfig config;
    std::string trace_path, out_path, summary_path, gyro_path;
    bool use_pty = false, duration_set = false;
    double speed = 1.0, linger = 1.0, wait_open = 0.0;
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        auto value = [&]() -> const char* {
            if (i + 1 >= argc) fail(arg + " needs a value");
            return argv[++i];
        };
        if (arg == "-h" || arg == "--help") {
            fputs(kUsage, stdout);
            return 0;
        } else if (arg == "--trace") {
            trace_path = value();
        } else if (arg == "--out") {
            out_path = value();
        } else if (arg == "--pty") {
            use_pty = true;
        } else if (arg == "--speed") {
            speed = parse_number(value(), "--speed");
        } else if (arg == "--linger") {
            linger = parse_number(value(), "--linger");
        } else if (arg == "--wait-open") {
            wait_open = parse_number(value(), "--wait-open");
            if (wait_open <= 0) fail("--wait-open must be positive");
        } else if (arg == "--duration") {
            config.duration_s = parse_number(value(), "--duration");
            duration_set = true;
        } else if (arg == "--seed") {
            config.seed = static_cast<uint64_t>(parse_number(value(), "--seed"));
        } else if (arg == "--wap-channel") {
            config.wap_channel = static_cast<int>(parse_number(value(), "--wap-channel"));
        } else if (arg == "--baud") {
            config.baud = static_cast<uint32_t>(parse_number(value(), "--baud"));
        } else if (arg == "--radio-loss") {
            config.faults.radio_loss = parse_probability(value(), "--radio-loss");
        } else if (arg == "--radio-dup") {
            config.faults.radio_dup = parse_probability(value(), "--radio-dup");
        } else if (arg == "--serial-corrupt") {
            config.faults.serial_corrupt = parse_probability(value(), "--serial-corrupt");
        } else if (arg == "--node-reboot") {
            config.faults.reboots.push_back(parse_reboot(value()));
        } else if (arg == "--wap-loss") {
            config.faults.wap_losses.push_back(parse_wap_loss(value()));
        } else if (arg == "--hello-request") {
            config.faults.hello_requests.push_back(parse_number(value(), "--hello-request"));
        } else if (arg == "--hello-flood") {
            const FaultPlan::Stall span = parse_stall(value());
            config.faults.hello_floods.push_back({span.from_s, span.to_s});
        } else if (arg == "--coord-stall") {
            config.faults.coordinator_stalls.push_back(parse_stall(value()));
        } else if (arg == "--attack") {
            const std::string mode = value();
            if (mode == "spoof") {
                config.attack.spoof = true;
            } else if (mode == "replay") {
                config.attack.replay = true;
            } else {
                fail("--attack: expected spoof or replay, got " + mode);
            }
        } else if (arg == "--attack-rate") {
            config.attack.rate_hz = parse_number(value(), "--attack-rate");
            if (config.attack.rate_hz <= 0 || config.attack.rate_hz > 1000)
                fail("--attack-rate must be in (0, 1000]");
        } else if (arg == "--gyro") {
            gyro_path = value();
        } else if (arg == "--gyro-bias") {
            config.gyro.bias_dps = parse_number(value(), "--gyro-bias");
        } else if (arg == "--gyro-wander") {
            config.gyro.wander_dps = parse_number(value(), "--gyro-wander");
        } else if (arg == "--gyro-drift") {
            config.gyro.drift_dps_per_min = parse_number(value(), "--gyro-drift");
        } else if (arg == "--gyro-noise") {
            config.gyro.noise_dps = parse_number(value(), "--gyro-noise");
        } else if (arg == "--gyro-outage") {
            const FaultPlan::Stall span = parse_stall(value(), "--gyro-outage");
            config.gyro.outages.push_back({span.from_s, span.to_s});
        } else if (arg == "--summary-json") {
            summary_path = value();
        } else {
            fail("unknown option " + arg + " (see --help)");
        }
    }
    if (trace_path.empty()) fail("--trace FILE is required (see --help)");
    if (out_path.empty() && !use_pty) fail("nothing to write: give --out FILE and/or --pty");
    if (config.wap_channel < 1 || config.wap_channel > 14) fail("--wap-channel must be 1..14");
    if (config.baud < 9600) fail("--baud must be at least 9600");

    RssiTrace trace;
    std::string error;
    if (!trace.load(trace_path, &error)) fail(error);
    if (trace.node_ids().size() > rssilink::kMaxNodes)
        fail("the trace has more nodes than a coordinator serves (10)");
    HeadingTrace headings;
    if (!gyro_path.empty()) {
        if (!headings.load(gyro_path, &error)) fail(error);
        if (config.gyro.bias_dps < 0 || config.gyro.wander_dps < 0 || config.gyro.noise_dps < 0)
            fail("--gyro-bias, --gyro-wander and --gyro-noise must not be negative");
        config.gyro.trace = &headings;
    }
    if (!duration_set) config.duration_s = trace.end_s();
    if (config.duration_s <= 0) fail("--duration must be positive");

    SerialLine line(config.seed, config.faults.serial_corrupt);
    RawFileSink file;
    PtySink pty;
    if (!out_path.empty()) {
        if (!file.open(out_path, &error)) fail(error);
        line.add_file(&file);
    }
    if (use_pty) {
        if (!pty.open(speed, &error)) fail(error);
        printf("pty: %s\n", pty.slave_path().c_str());
        fflush(stdout);
        if (wait_open > 0) {
            if (!pty.wait_for_open(wait_open)) fail("--wait-open: no CCU opened the pty");
            printf("opened\n");
            fflush(stdout);
        }
        line.add_pty(&pty);
    }

    World world(config, trace, line);
    // The firmware on the boards: the real apps over the SIL's HAL adapters.
    std::vector<std::unique_ptr<SilNode>> nodes;
    for (auto& board : world.nodes()) {
        nodes.emplace_back(new SilNode(*board, config.master_key));
        board->attach(nodes.back().get());
    }
    SilCoordinator coordinator(world.coordinator(), world.node_mask(), config.baud,
                               config.master_key);
    world.coordinator().attach(&coordinator);
    world.run();
    const std::string summary = world.summary_json(
        firmware_summary_json(nodes, coordinator, world.coordinator().scans()));
    file.close();
    if (use_pty) {
        pty.wait_until(config.duration_s + linger * speed);
        pty.close();
    }
    fputs(summary.c_str(), stderr);
    if (!summary_path.empty()) {
        FILE* f = fopen(summary_path.c_str(), "w");
        if (!f) fail("cannot write " + summary_path);
        fputs(summary.c_str(), f);
        fclose(f);
    }
    return 0;
}
