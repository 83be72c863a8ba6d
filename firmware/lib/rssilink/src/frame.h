// Serial frames: COBS(version | type | body | CRC-16 LE) followed by 0x00.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "cobs.h"
#include "messages.h"

namespace rssilink {

constexpr uint8_t kDelimiter = 0x00;
constexpr size_t kMaxDecodedFrame = kMaxBodySize + 4;                     // 254
constexpr size_t kMaxEncodedFrame = cobs_max_encoded(kMaxDecodedFrame);  // 256
constexpr size_t kMaxWireFrame = kMaxEncodedFrame + 1;                   // + delimiter

// Frame `body` as message `type` into `out` (capacity `cap`, kMaxWireFrame is
// always enough), delimiter included. Returns the wire length, 0 if it does not fit.
size_t encode_frame(uint8_t type, const uint8_t* body, size_t body_len, uint8_t* out,
                    size_t cap, uint8_t version = kProtocolVersion);

template <typename Msg>
size_t encode_message(const Msg& msg, uint8_t type, uint8_t* out, size_t cap) {
    uint8_t body[kMaxBodySize];
    return encode_frame(type, body, encode_body(msg, body), out, cap);
}
inline size_t encode_frame(const Reading& m, uint8_t* out, size_t cap) {
    return encode_message(m, kMsgReading, out, cap);
}
inline size_t encode_frame(const Hello& m, uint8_t* out, size_t cap) {
    return encode_message(m, kMsgHello, out, cap);
}
inline size_t encode_frame(const Status& m, uint8_t* out, size_t cap) {
    return encode_message(m, kMsgStatus, out, cap);
}
inline size_t encode_frame(const Health& m, uint8_t* out, size_t cap) {
    return encode_message(m, kMsgHealth, out, cap);
}
inline size_t encode_frame(const Heading& m, uint8_t* out, size_t cap) {
    return encode_message(m, kMsgHeading, out, cap);
}

// What a decoder threw away; the same counters as host/protocol.py's DecoderStats.
struct DecoderCounters {
    uint32_t frames_ok;
    uint32_t crc_failures;      // damaged in transit
    uint32_t malformed;         // runts, oversize, good CRC with impossible content
    uint32_t unknown_type;      // good CRC, unknown message type
    uint32_t version_mismatch;  // good CRC, other protocol version
    uint32_t bytes_skipped;     // bytes of rejected frames
};

// Byte-at-a-time decoder with resynchronisation at every 0x00. After feed()
// returns true, type()/body()/body_len() describe a frame whose CRC, version
// and type were checked (the body's layout is the caller's to check with
// decode_body, which counts a failure via note_malformed()).
class FrameDecoder {
public:
    bool feed(uint8_t byte);

    uint8_t type() const { return decoded_[1]; }
    const uint8_t* body() const { return decoded_ + 2; }
    size_t body_len() const { return decoded_len_ - 4; }
    void note_malformed();
    const DecoderCounters& counters() const { return counters_; }

    template <typename Msg>
    bool take(Msg* out) {
        if (decode_body(body(), body_len(), out)) return true;
        note_malformed();
        return false;
    }

private:
    bool finish();
    void reject(uint32_t* counter);

    uint8_t encoded_[kMaxEncodedFrame];
    uint8_t decoded_[kMaxEncodedFrame];  // garbage may decode longer than a real frame
    size_t encoded_len_ = 0;
    size_t decoded_len_ = 0;
    size_t accepted_len_ = 0;  // encoded length of the frame feed() last accepted
    bool discarding_ = false;  // frame grew past kMaxEncodedFrame: skip to the next 0x00
    DecoderCounters counters_{};
};

}  // namespace rssilink
