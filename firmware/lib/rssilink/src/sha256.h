// SHA-256 (FIPS 180-4) and HMAC-SHA256 (RFC 2104), portable C++ with no heap,
// for the radio link's message authentication (auth.h). Tested against the
// FIPS 180-2 examples and the RFC 4231 HMAC test cases (test/test_link).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rssilink {

constexpr size_t kSha256Size = 32;
constexpr size_t kSha256Block = 64;

class Sha256 {
public:
    Sha256() { reset(); }
    void reset();
    void update(const uint8_t* data, size_t len);
    void finish(uint8_t out[kSha256Size]);  // the object must be reset() before reuse

    // The chaining state after whole blocks only (HMAC precomputes its keyed
    // inner and outer states this way, so a tag costs two compressions).
    struct State {
        uint32_t h[8];
        uint32_t blocks;  // 64-byte blocks absorbed
    };
    State state() const;  // only valid when no partial block is buffered
    void resume(const State& s);

private:
    void compress(const uint8_t block[kSha256Block]);

    uint32_t h_[8];
    uint8_t buf_[kSha256Block];
    size_t buf_len_;
    uint64_t total_;  // bytes absorbed
};

void sha256(const uint8_t* data, size_t len, uint8_t out[kSha256Size]);

// An HMAC-SHA256 key prepared once (keys are fixed for a boot): 64 bytes of
// state instead of the key, and two compressions per short message.
class HmacSha256Key {
public:
    HmacSha256Key() = default;
    HmacSha256Key(const uint8_t* key, size_t len) { set(key, len); }
    void set(const uint8_t* key, size_t len);
    void mac(const uint8_t* msg, size_t len, uint8_t out[kSha256Size]) const;

private:
    Sha256::State inner_{}, outer_{};
};

void hmac_sha256(const uint8_t* key, size_t key_len, const uint8_t* msg, size_t len,
                 uint8_t out[kSha256Size]);

// Compares without an early exit, so the time taken does not tell an attacker
// how many leading bytes of a forged tag were right.
bool equal_constant_time(const uint8_t* a, const uint8_t* b, size_t len);

}  // namespace rssilink
