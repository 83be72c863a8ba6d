// Fixed-capacity single-producer/single-consumer queue with a counted overflow.
//
// The producer (the ESP-NOW receive callback) and the consumer (loop()) each
// own one index; a full queue drops the new item and counts it instead of
// blocking or overwriting what the consumer has not read yet.
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rssilink {

template <typename T, size_t N>
class RingBuffer {
    static_assert(N >= 2 && (N & (N - 1)) == 0, "capacity must be a power of two");

public:
    // Producer side. Returns false (and counts) when full.
    bool push(const T& item) {
        const uint32_t head = head_;
        if (head - tail_ == N) {
            ++overflows_;
            return false;
        }
        slots_[head & (N - 1)] = item;
        head_ = head + 1;
        return true;
    }

    // Producer side, in place: a slot to fill, then commit(). nullptr when full.
    T* claim() {
        if (head_ - tail_ == N) {
            ++overflows_;
            return nullptr;
        }
        return &slots_[head_ & (N - 1)];
    }
    void commit() { head_ = head_ + 1; }

    // Consumer side.
    bool pop(T* out) {
        const uint32_t tail = tail_;
        if (tail == head_) return false;
        *out = slots_[tail & (N - 1)];
        tail_ = tail + 1;
        return true;
    }
    const T* peek() const { return tail_ == head_ ? nullptr : &slots_[tail_ & (N - 1)]; }
    void drop() {
        if (tail_ != head_) tail_ = tail_ + 1;
    }

    size_t size() const { return static_cast<size_t>(head_ - tail_); }
    size_t free_space() const { return N - size(); }
    static constexpr size_t capacity() { return N; }
    uint32_t overflows() const { return overflows_; }

private:
    T slots_[N];
    volatile uint32_t head_ = 0;  // written only by the producer
    volatile uint32_t tail_ = 0;  // written only by the consumer
    volatile uint32_t overflows_ = 0;
};

}  // namespace rssilink
