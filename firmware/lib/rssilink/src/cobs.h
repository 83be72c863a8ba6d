// Consistent-overhead byte stuffing: removes every 0x00 so 0x00 can delimit frames.
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rssilink {

// Worst-case encoded size of `len` bytes (without the delimiter).
constexpr size_t cobs_max_encoded(size_t len) { return len + len / 254 + 1; }

// Encode `len` bytes into `out` (capacity `cap`). Returns the encoded length, or
// 0 if `out` is too small. The delimiter is not written.
size_t cobs_encode(const uint8_t* in, size_t len, uint8_t* out, size_t cap);

// Decode one block (holding no 0x00) into `out` (capacity `cap`). Returns false
// if a code byte points past the end (only damage does that) or `out` is too
// small; otherwise sets *out_len.
bool cobs_decode(const uint8_t* in, size_t len, uint8_t* out, size_t cap, size_t* out_len);

}  // namespace rssilink
