#include "frame.h"

#include <string.h>

#include "crc16.h"
#include "wire.h"

namespace rssilink {

size_t encode_frame(uint8_t type, const uint8_t* body, size_t body_len, uint8_t* out,
                    size_t cap, uint8_t version) {
    if (body_len > kMaxBodySize) return 0;
    uint8_t decoded[kMaxDecodedFrame];
    decoded[0] = version;
    decoded[1] = type;
    memcpy(decoded + 2, body, body_len);
    put_u16(decoded + 2 + body_len, crc16(decoded, body_len + 2));
    const size_t n = cobs_encode(decoded, body_len + 4, out, cap);
    if (n == 0 || n >= cap) return 0;
    out[n] = kDelimiter;
    return n + 1;
}

bool FrameDecoder::feed(uint8_t byte) {
    if (byte == kDelimiter) {
        if (discarding_) {
            discarding_ = false;
            return false;
        }
        return finish();
    }
    if (discarding_) {
        ++counters_.bytes_skipped;
        return false;
    }
    if (encoded_len_ == kMaxEncodedFrame) {  // no delimiter in time: oversize
        ++counters_.malformed;
        counters_.bytes_skipped += static_cast<uint32_t>(encoded_len_) + 1;
        encoded_len_ = 0;
        discarding_ = true;
        return false;
    }
    encoded_[encoded_len_++] = byte;
    return false;
}

bool FrameDecoder::finish() {
    if (encoded_len_ == 0) return false;  // back-to-back delimiters are padding
    // A broken COBS structure is damage in transit, like a CRC mismatch: one
    // damaged frame is always exactly one crc_failure.
    if (!cobs_decode(encoded_, encoded_len_, decoded_, sizeof decoded_, &decoded_len_)) {
        reject(&counters_.crc_failures);
        return false;
    }
    if (decoded_len_ < 4) {
        reject(&counters_.malformed);
        return false;
    }
    const uint16_t crc = crc16(decoded_, decoded_len_ - 2);
    if (crc != get_u16(decoded_ + decoded_len_ - 2)) {
        reject(&counters_.crc_failures);
        return false;
    }
    if (decoded_[0] != kProtocolVersion) {
        reject(&counters_.version_mismatch);
        return false;
    }
    const uint8_t t = decoded_[1];
    if (t != kMsgReading && t != kMsgHello && t != kMsgStatus && t != kMsgHealth &&
        t != kMsgHeading &&
        t != kMsgHelloRequest) {
        reject(&counters_.unknown_type);
        return false;
    }
    accepted_len_ = encoded_len_;
    encoded_len_ = 0;
    ++counters_.frames_ok;
    return true;
}

void FrameDecoder::reject(uint32_t* counter) {
    ++*counter;
    counters_.bytes_skipped += static_cast<uint32_t>(encoded_len_);
    encoded_len_ = 0;
    decoded_len_ = 0;
}

void FrameDecoder::note_malformed() {
    // The frame was counted as good when its CRC matched; move it over (once).
    if (accepted_len_ == 0) return;
    --counters_.frames_ok;
    ++counters_.malformed;
    counters_.bytes_skipped += static_cast<uint32_t>(accepted_len_);
    accepted_len_ = 0;
}

}  // namespace rssilink
