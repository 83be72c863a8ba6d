// The portable link library: wire formats, framing, timing and the node and
// coordinator logic over a HAL. No heap, no exceptions, no Arduino.
#pragma once
#include "addressing.h"
#include "auth.h"
#include "cobs.h"
#include "coordinator_app.h"
#include "crc16.h"
#include "frame.h"
#include "gyro_heading.h"
#include "hal.h"
#include "led_pattern.h"
#include "messages.h"
#include "mpu6050.h"
#include "node_app.h"
#include "ring_buffer.h"
#include "schedule.h"
#include "sha256.h"
