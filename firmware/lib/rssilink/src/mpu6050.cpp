#include "mpu6050.h"

namespace rssilink {

bool Mpu6050::write_checked(uint8_t reg, uint8_t value) {
    uint8_t back = 0;
    return bus_.write_register(setup_.address, reg, value) &&
           bus_.read_registers(setup_.address, reg, &back, 1) && back == value;
}

bool Mpu6050::begin() {
    who_am_i_ = 0;
    if (!bus_.read_registers(setup_.address, mpu6050::kRegWhoAmI, &who_am_i_, 1)) return false;
    bool known = false;
    for (uint8_t id : mpu6050::kWhoAmI) known = known || who_am_i_ == id;
    // Wake first: the chip boots asleep and ignores the other registers until then.
    return known && write_checked(mpu6050::kRegPwrMgmt1, mpu6050::kPwrClockPllX) &&
           write_checked(mpu6050::kRegSmplrtDiv, setup_.smplrt_div) &&
           write_checked(mpu6050::kRegConfig, setup_.dlpf_cfg & 0x07u) &&
           write_checked(mpu6050::kRegGyroConfig, mpu6050::kGyroFullScale250);
}

bool Mpu6050::read_rate_z(int16_t* raw) {
    uint8_t b[2];
    if (!bus_.read_registers(setup_.address, mpu6050::kRegGyroZoutH, b, 2)) return false;
    *raw = static_cast<int16_t>(static_cast<uint16_t>(b[0] << 8 | b[1]));  // big-endian
    return true;
}

}  // namespace rssilink
