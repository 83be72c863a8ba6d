// An MPU-6050-class gyro over I2C: the registers the heading needs (the yaw
// rate, GYRO_ZOUT), set up and read through a bus interface, so the same code
// runs on the chip (Wire, src/node) and against a simulated chip (sil/, tests).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rssilink {

// Register-level I2C: both calls return false when the transfer failed (no
// acknowledge, a bus error, fewer bytes than asked). They may take the time of
// the transfer (~0.1 ms at 400 kHz) and never more than the bus's clock-stretch
// limit: loop() only, never a callback.
class I2cBus {
public:
    virtual bool write_register(uint8_t address, uint8_t reg, uint8_t value) = 0;
    virtual bool read_registers(uint8_t address, uint8_t reg, uint8_t* out, size_t len) = 0;

protected:
    ~I2cBus() = default;
};

namespace mpu6050 {
constexpr uint8_t kRegSmplrtDiv = 0x19;
constexpr uint8_t kRegConfig = 0x1A;
constexpr uint8_t kRegGyroConfig = 0x1B;
constexpr uint8_t kRegGyroZoutH = 0x47;
constexpr uint8_t kRegPwrMgmt1 = 0x6B;
constexpr uint8_t kRegWhoAmI = 0x75;
constexpr uint8_t kPwrClockPllX = 0x01;    // awake, clocked from the X gyro's PLL
constexpr uint8_t kGyroFullScale250 = 0x00;  // +-250 deg/s: 131 LSB per deg/s
constexpr int32_t kLsbPerDps = 131;
// WHO_AM_I of the chips with this register map: MPU-6050, MPU-6500, MPU-9250.
constexpr uint8_t kWhoAmI[] = {0x68, 0x70, 0x71};
}  // namespace mpu6050

struct GyroSetup {
    uint8_t address;
    uint8_t smplrt_div;
    uint8_t dlpf_cfg;
};

class Mpu6050 {
public:
    Mpu6050(I2cBus& bus, const GyroSetup& setup) : bus_(bus), setup_(setup) {}

    // Identify the chip, wake it and set rate, filter and range, reading each
    // register back. False if any step failed (`who_am_i()` tells a wrong chip).
    bool begin();
    // The latest yaw rate (raw, 131 LSB per deg/s); false if the read failed.
    bool read_rate_z(int16_t* raw);
    uint8_t who_am_i() const { return who_am_i_; }

private:
    bool write_checked(uint8_t reg, uint8_t value);

    I2cBus& bus_;
    GyroSetup setup_;
    uint8_t who_am_i_ = 0;
};

}  // namespace rssilink
