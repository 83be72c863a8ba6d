#include "crc16.h"

namespace rssilink {

// Bitwise rather than table-driven: 8 shifts per byte is plenty at serial
// speeds and keeps 512 bytes of table out of the ESP8266's scarce RAM.
uint16_t crc16_update(uint16_t crc, const uint8_t* data, size_t len) {
    for (size_t i = 0; i < len; ++i) {
        crc ^= static_cast<uint16_t>(data[i] << 8);
        for (int bit = 0; bit < 8; ++bit) {
            crc = (crc & 0x8000) ? static_cast<uint16_t>((crc << 1) ^ 0x1021)
                                 : static_cast<uint16_t>(crc << 1);
        }
    }
    return crc;
}

}  // namespace rssilink
