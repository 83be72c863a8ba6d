#include "sha256.h"

#include <string.h>

namespace rssilink {

namespace {

const uint32_t kRound[64] = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
    0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
    0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
    0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
    0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
    0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
    0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
    0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
    0xc67178f2};

const uint32_t kInitial[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                              0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};

inline uint32_t rotr(uint32_t x, unsigned n) { return (x >> n) | (x << (32 - n)); }

inline uint32_t load_be32(const uint8_t* p) {
    return (static_cast<uint32_t>(p[0]) << 24) | (static_cast<uint32_t>(p[1]) << 16) |
           (static_cast<uint32_t>(p[2]) << 8) | static_cast<uint32_t>(p[3]);
}

inline void store_be32(uint8_t* p, uint32_t v) {
    p[0] = static_cast<uint8_t>(v >> 24);
    p[1] = static_cast<uint8_t>(v >> 16);
    p[2] = static_cast<uint8_t>(v >> 8);
    p[3] = static_cast<uint8_t>(v);
}

}  // namespace

void Sha256::reset() {
    memcpy(h_, kInitial, sizeof h_);
    buf_len_ = 0;
    total_ = 0;
}

// The message schedule is kept as a 16-word window rather than 64 words: 192
// bytes less stack on a chip with a 4 KiB system stack.
void Sha256::compress(const uint8_t block[kSha256Block]) {
    uint32_t w[16];
    for (int i = 0; i < 16; ++i) w[i] = load_be32(block + 4 * i);
    uint32_t a = h_[0], b = h_[1], c = h_[2], d = h_[3], e = h_[4], f = h_[5], g = h_[6],
             h = h_[7];
    for (int i = 0; i < 64; ++i) {
        if (i >= 16) {
            const uint32_t w15 = w[(i - 15) & 15], w2 = w[(i - 2) & 15];
            const uint32_t s0 = rotr(w15, 7) ^ rotr(w15, 18) ^ (w15 >> 3);
            const uint32_t s1 = rotr(w2, 17) ^ rotr(w2, 19) ^ (w2 >> 10);
            w[i & 15] += s0 + w[(i - 7) & 15] + s1;
        }
        const uint32_t S1 = rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25);
        const uint32_t ch = (e & f) ^ (~e & g);
        const uint32_t t1 = h + S1 + ch + kRound[i] + w[i & 15];
        const uint32_t S0 = rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22);
        const uint32_t maj = (a & b) ^ (a & c) ^ (b & c);
        const uint32_t t2 = S0 + maj;
        h = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = b;
        b = a;
        a = t1 + t2;
    }
    h_[0] += a;
    h_[1] += b;
    h_[2] += c;
    h_[3] += d;
    h_[4] += e;
    h_[5] += f;
    h_[6] += g;
    h_[7] += h;
}

void Sha256::update(const uint8_t* data, size_t len) {
    total_ += len;
    if (buf_len_ > 0) {
        const size_t take = len < kSha256Block - buf_len_ ? len : kSha256Block - buf_len_;
        memcpy(buf_ + buf_len_, data, take);
        buf_len_ += take;
        data += take;
        len -= take;
        if (buf_len_ < kSha256Block) return;
        compress(buf_);
        buf_len_ = 0;
    }
    while (len >= kSha256Block) {
        compress(data);
        data += kSha256Block;
        len -= kSha256Block;
    }
    memcpy(buf_, data, len);
    buf_len_ = len;
}

void Sha256::finish(uint8_t out[kSha256Size]) {
    const uint64_t bits = total_ * 8u;
    buf_[buf_len_++] = 0x80;
    if (buf_len_ > kSha256Block - 8) {
        memset(buf_ + buf_len_, 0, kSha256Block - buf_len_);
        compress(buf_);
        buf_len_ = 0;
    }
    memset(buf_ + buf_len_, 0, kSha256Block - 8 - buf_len_);
    store_be32(buf_ + 56, static_cast<uint32_t>(bits >> 32));
    store_be32(buf_ + 60, static_cast<uint32_t>(bits));
    compress(buf_);
    for (int i = 0; i < 8; ++i) store_be32(out + 4 * i, h_[i]);
}

Sha256::State Sha256::state() const {
    State s;
    memcpy(s.h, h_, sizeof s.h);
    s.blocks = static_cast<uint32_t>(total_ / kSha256Block);
    return s;
}

void Sha256::resume(const State& s) {
    memcpy(h_, s.h, sizeof h_);
    buf_len_ = 0;
    total_ = static_cast<uint64_t>(s.blocks) * kSha256Block;
}

void sha256(const uint8_t* data, size_t len, uint8_t out[kSha256Size]) {
    Sha256 h;
    h.update(data, len);
    h.finish(out);
}

void HmacSha256Key::set(const uint8_t* key, size_t len) {
    uint8_t block[kSha256Block] = {};
    if (len > kSha256Block) {
        sha256(key, len, block);  // RFC 2104: longer keys are hashed first
    } else {
        memcpy(block, key, len);
    }
    Sha256 h;
    for (uint8_t& b : block) b ^= 0x36;
    h.update(block, sizeof block);
    inner_ = h.state();
    h.reset();
    for (uint8_t& b : block) b ^= 0x36 ^ 0x5c;
    h.update(block, sizeof block);
    outer_ = h.state();
    memset(block, 0, sizeof block);
}

void HmacSha256Key::mac(const uint8_t* msg, size_t len, uint8_t out[kSha256Size]) const {
    Sha256 h;
    h.resume(inner_);
    h.update(msg, len);
    uint8_t inner_hash[kSha256Size];
    h.finish(inner_hash);
    h.resume(outer_);
    h.update(inner_hash, sizeof inner_hash);
    h.finish(out);
}

void hmac_sha256(const uint8_t* key, size_t key_len, const uint8_t* msg, size_t len,
                 uint8_t out[kSha256Size]) {
    HmacSha256Key(key, key_len).mac(msg, len, out);
}

bool equal_constant_time(const uint8_t* a, const uint8_t* b, size_t len) {
    uint8_t diff = 0;
    for (size_t i = 0; i < len; ++i) diff |= static_cast<uint8_t>(a[i] ^ b[i]);
    return diff == 0;
}

}  // namespace rssilink
