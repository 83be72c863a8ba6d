#include "cobs.h"

namespace rssilink {

size_t cobs_encode(const uint8_t* in, size_t len, uint8_t* out, size_t cap) {
    if (cap < cobs_max_encoded(len)) return 0;
    size_t code_at = 0;  // where the current block's code byte goes
    size_t o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < len; ++i) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
            continue;
        }
        out[o++] = in[i];
        if (++code == 0xFF) {  // a full block of 254 bytes, no zero after it
            out[code_at] = code;
            code_at = o++;
            code = 1;
        }
    }
    out[code_at] = code;
    return o;
}

bool cobs_decode(const uint8_t* in, size_t len, uint8_t* out, size_t cap, size_t* out_len) {
    size_t i = 0, o = 0;
    while (i < len) {
        const uint8_t code = in[i++];
        if (code == 0 || code - 1u > len - i) return false;
        if (o + code - 1u > cap) return false;
        for (uint8_t k = 1; k < code; ++k) out[o++] = in[i++];
        if (code != 0xFF && i < len) {
            if (o == cap) return false;
            out[o++] = 0;
        }
    }
    *out_len = o;
    return true;
}

}  // namespace rssilink
