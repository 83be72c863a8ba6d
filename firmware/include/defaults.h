// Every tunable of the firmware, in one place. Override any of them with a
// build flag (-DDEFAULT_SAMPLE_PERIOD_MS=100) in platformio.ini or
// platformio_override.ini; the code never hard-codes these numbers.
#pragma once

// ---- node sampling ---------------------------------------------------------------
// Period of the RSSI sampler; deadlines are drift-free (next = previous + period).
#ifndef DEFAULT_SAMPLE_PERIOD_MS
#define DEFAULT_SAMPLE_PERIOD_MS 50u
#endif

// ---- node WiFi association -------------------------------------------------------
// How long one association attempt may take before it counts as failed.
#ifndef DEFAULT_CONNECT_TIMEOUT_MS
#define DEFAULT_CONNECT_TIMEOUT_MS 8000u
#endif
// Reconnect backoff: first wait, doubling up to the cap (plus up to 25 % jitter).
#ifndef DEFAULT_RECONNECT_BASE_MS
#define DEFAULT_RECONNECT_BASE_MS 500u
#endif
#ifndef DEFAULT_RECONNECT_MAX_MS
#define DEFAULT_RECONNECT_MAX_MS 16000u
#endif

// Least time between two answers to the coordinator's challenges (a replayed
// challenge cannot make a node transmit at line rate).
#ifndef DEFAULT_CONFIRM_MIN_INTERVAL_MS
#define DEFAULT_CONFIRM_MIN_INTERVAL_MS 20u
#endif

// ---- coordinator -----------------------------------------------------------------
#ifndef DEFAULT_SERIAL_BAUD
#define DEFAULT_SERIAL_BAUD 115200u
#endif
// STATUS frame period.
#ifndef DEFAULT_STATUS_PERIOD_MS
#define DEFAULT_STATUS_PERIOD_MS 1000u
#endif
// Slots of the ESP-NOW receive ring (the receive callback only copies into it).
#ifndef DEFAULT_RX_RING_SLOTS
#define DEFAULT_RX_RING_SLOTS 32u
#endif
// Bytes of the serial transmit queue in front of the UART FIFO (power of two).
#ifndef DEFAULT_TX_QUEUE_BYTES
#define DEFAULT_TX_QUEUE_BYTES 2048u
#endif
// Rescan for the WAP when no node has reported an associated reading for this long
// (at boot: DEFAULT_WIFI_CHANNEL may be wrong; later: the WAP may have moved to
// another channel, taking the nodes with it).
#ifndef DEFAULT_RESCAN_SILENCE_MS
#define DEFAULT_RESCAN_SILENCE_MS 3000u
#endif
// Backoff between unsuccessful scans for the WAP.
#ifndef DEFAULT_SCAN_RETRY_BASE_MS
#define DEFAULT_SCAN_RETRY_BASE_MS 1000u
#endif
#ifndef DEFAULT_SCAN_RETRY_MAX_MS
#define DEFAULT_SCAN_RETRY_MAX_MS 30000u
#endif
// Channel the coordinator listens on before its first scan succeeds.
#ifndef DEFAULT_WIFI_CHANNEL
#define DEFAULT_WIFI_CHANNEL 6u
#endif
// Least time between two HELLOs sent in answer to HELLO_REQUEST; requests in
// between are coalesced into one late answer (a flood cannot crowd out readings).
#ifndef DEFAULT_HELLO_MIN_INTERVAL_MS
#define DEFAULT_HELLO_MIN_INTERVAL_MS 500u
#endif
// Authenticated readings of a session the coordinator has not confirmed yet (a
// node that just booted, or a replay) wait here per node until the node answers
// a challenge; at most this many, for at most DEFAULT_PENDING_MAX_AGE_MS.
#ifndef DEFAULT_PENDING_READINGS
#define DEFAULT_PENDING_READINGS 4u
#endif
#ifndef DEFAULT_PENDING_MAX_AGE_MS
#define DEFAULT_PENDING_MAX_AGE_MS 1000u
#endif
// A challenge without an answer is repeated (with a fresh nonce) after this long.
#ifndef DEFAULT_CHALLENGE_RETRY_MS
#define DEFAULT_CHALLENGE_RETRY_MS 100u
#endif
// Freshness: a reading is refused as stale when it arrives later than this
// after the node took it, judged on the node's own clock against an anchor that
// the node's latest challenge answer gave (so recordings and relays of readings
// the coordinator never heard are refused too, not only older counters).
#ifndef DEFAULT_MAX_READING_DELAY_MS
#define DEFAULT_MAX_READING_DELAY_MS 100u
#endif
// Each node is challenged again this often while its session is confirmed: a
// fresh clock anchor (crystals drift apart by up to ~60 ppm: 0.6 ms per 10 s).
#ifndef DEFAULT_REANCHOR_MS
#define DEFAULT_REANCHOR_MS 10000u
#endif
// Channels kept from one scan (several BSSIDs may carry the SSID); the
// coordinator tries them in turn, strongest first, before scanning again.
#ifndef DEFAULT_SCAN_CANDIDATES
#define DEFAULT_SCAN_CANDIDATES 4u
#endif
// Node ids the coordinator accepts, as a bit mask (bit k = node id k).
// 0x1F = target 0 and references 1-4; add bits 5+ for extra targets. At most 10
// bits: the SDK's limit of encrypted ESP-NOW peers in station mode (checked at
// compile time).
#ifndef DEFAULT_NODE_ID_MASK
#define DEFAULT_NODE_ID_MASK 0x1Fu
#endif

// ---- addressing ------------------------------------------------------------------
// Every node sets its station MAC to this locally administered prefix + its id,
// so the coordinator knows every peer's MAC without a table. The coordinator
// uses the prefix + DEFAULT_COORDINATOR_MAC_SUFFIX.
#ifndef DEFAULT_MAC_PREFIX
#define DEFAULT_MAC_PREFIX {0x02, 0x52, 0x53, 0x53, 0x49}
#endif
#ifndef DEFAULT_COORDINATOR_MAC_SUFFIX
#define DEFAULT_COORDINATOR_MAC_SUFFIX 0xFEu
#endif

// ---- soft-AP (wap env) -----------------------------------------------------------
#ifndef DEFAULT_WAP_CHANNEL
#define DEFAULT_WAP_CHANNEL 6u
#endif
// Beacon interval of the ESP8266 soft-AP in time units of 1.024 ms (100 = 102.4 ms).
#ifndef DEFAULT_WAP_BEACON_TU
#define DEFAULT_WAP_BEACON_TU 100u
#endif
// The ESP8266 soft-AP takes at most 8 stations: with the wap env at most 8 nodes.
#ifndef DEFAULT_WAP_MAX_STATIONS
#define DEFAULT_WAP_MAX_STATIONS 8u
#endif

// ---- status LED ------------------------------------------------------------------
// GPIO of the on-board LED (NodeMCU: GPIO2, active low).
#ifndef DEFAULT_LED_PIN
#define DEFAULT_LED_PIN 2
#endif
#ifndef DEFAULT_LED_ACTIVE_LOW
#define DEFAULT_LED_ACTIVE_LOW 1
#endif
// Blink half-period while a node has no association.
#ifndef DEFAULT_LED_BLINK_MS
#define DEFAULT_LED_BLINK_MS 125u
#endif
// A failed SDK call: two short flashes every period, on any board, until reset.
#ifndef DEFAULT_LED_FAULT_PERIOD_MS
#define DEFAULT_LED_FAULT_PERIOD_MS 1000u
#endif

// ---- optional gyro on a target node (the build flag -DWITH_GYRO=1; docs/hardware.md) ----
// An MPU-6050-class gyro on I2C; the node integrates its yaw rate into a heading
// and sends it with every reading (link version 3, docs/protocol.md).
// 7-bit I2C address: 0x68 with AD0 low, 0x69 with AD0 high.
#ifndef DEFAULT_GYRO_I2C_ADDRESS
#define DEFAULT_GYRO_I2C_ADDRESS 0x68u
#endif
// NodeMCU D2 (GPIO4) = SDA, D1 (GPIO5) = SCL: the core's Wire defaults.
#ifndef DEFAULT_GYRO_SDA_PIN
#define DEFAULT_GYRO_SDA_PIN 4
#endif
#ifndef DEFAULT_GYRO_SCL_PIN
#define DEFAULT_GYRO_SCL_PIN 5
#endif
#ifndef DEFAULT_GYRO_I2C_CLOCK_HZ
#define DEFAULT_GYRO_I2C_CLOCK_HZ 400000u
#endif
// Period of the yaw-rate reads (5 ms = 200 Hz); the chip samples at the same rate
// (1 kHz / (1 + DEFAULT_GYRO_SMPLRT_DIV)) behind its low-pass filter.
#ifndef DEFAULT_GYRO_PERIOD_MS
#define DEFAULT_GYRO_PERIOD_MS 5u
#endif
#ifndef DEFAULT_GYRO_SMPLRT_DIV
#define DEFAULT_GYRO_SMPLRT_DIV 4u
#endif
// CONFIG.DLPF_CFG: 3 = 42 Hz gyro bandwidth (below the 100 Hz Nyquist of 200 Hz reads).
#ifndef DEFAULT_GYRO_DLPF_CFG
#define DEFAULT_GYRO_DLPF_CFG 3u
#endif
// +1: the chip lies flat, component side up (a counter-clockwise turn seen from above
// is a growing heading); -1: mounted upside down.
#ifndef DEFAULT_GYRO_Z_SIGN
#define DEFAULT_GYRO_Z_SIGN 1
#endif
// At boot the robot must stand still this long: the mean rate is the bias.
#ifndef DEFAULT_GYRO_CALIBRATION_MS
#define DEFAULT_GYRO_CALIBRATION_MS 2000u
#endif
// "Still": every rate read within a window lies within this spread (max - min),
// in centi-degrees per second (noise of an MPU-6050 at 42 Hz: ~0.05 deg/s RMS).
#ifndef DEFAULT_GYRO_REST_SPREAD_CDPS
#define DEFAULT_GYRO_REST_SPREAD_CDPS 60
#endif
// After calibration, every still window this long whose mean lies within
// DEFAULT_GYRO_REST_RATE_CDPS of the bias moves the bias 1/2^DEFAULT_GYRO_REST_GAIN_SHIFT
// of the way to that mean: the bias's slow wander is followed whenever the robot
// stands or drives straight; a turn slower than that limit would be taken for bias.
#ifndef DEFAULT_GYRO_REST_WINDOW_MS
#define DEFAULT_GYRO_REST_WINDOW_MS 1000u
#endif
#ifndef DEFAULT_GYRO_REST_RATE_CDPS
#define DEFAULT_GYRO_REST_RATE_CDPS 20
#endif
#ifndef DEFAULT_GYRO_REST_GAIN_SHIFT
#define DEFAULT_GYRO_REST_GAIN_SHIFT 2u
#endif
// A gap between two reads longer than this (a stalled loop) is flagged: the rate
// is assumed constant across it.
#ifndef DEFAULT_GYRO_MAX_GAP_MS
#define DEFAULT_GYRO_MAX_GAP_MS 50u
#endif
// After an I2C failure the chip is set up again at most this often.
#ifndef DEFAULT_GYRO_RETRY_MS
#define DEFAULT_GYRO_RETRY_MS 1000u
#endif
