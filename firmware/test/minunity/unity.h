// A small stand-in for the Unity test framework's assertion macros, so the
// native tests build with nothing but the host g++ (`make -C firmware test`).
// `pio test -e native` compiles the same test files against real Unity instead.
#pragma once
#include <stdint.h>
#include <stdio.h>
#include <string.h>

namespace minunity {
struct State {
    int tests = 0;
    int failures = 0;
    bool current_failed = false;
    const char* current = "";
};
inline State& state() {
    static State s;
    return s;
}
inline void fail(const char* file, int line, const char* what) {
    State& s = state();
    if (!s.current_failed) printf("FAIL %s (%s:%d): %s\n", s.current, file, line, what);
    s.current_failed = true;
}
}  // namespace minunity

void setUp(void);
void tearDown(void);

#define UNITY_BEGIN() (minunity::state() = minunity::State{}, 0)
#define UNITY_END()                                                                    \
    (printf("%d Tests %d Failures 0 Ignored\n%s\n", minunity::state().tests,           \
            minunity::state().failures, minunity::state().failures ? "FAIL" : "OK"),  \
     minunity::state().failures)

#define RUN_TEST(fn)                                                          \
    do {                                                                      \
        minunity::State& s_ = minunity::state();                              \
        s_.current = #fn;                                                     \
        s_.current_failed = false;                                            \
        setUp();                                                              \
        fn();                                                                 \
        tearDown();                                                           \
        ++s_.tests;                                                           \
        if (s_.current_failed) ++s_.failures;                                 \
    } while (0)

#define MINUNITY_CHECK(cond, what)                                            \
    do {                                                                      \
        if (!(cond)) {                                                        \
            minunity::fail(__FILE__, __LINE__, what);                         \
            return;                                                           \
        }                                                                     \
    } while (0)

#define TEST_ASSERT_TRUE(c) MINUNITY_CHECK((c), #c " is false")
#define TEST_ASSERT_FALSE(c) MINUNITY_CHECK(!(c), #c " is true")
#define TEST_ASSERT_TRUE_MESSAGE(c, msg) MINUNITY_CHECK((c), msg)
#define TEST_ASSERT_EQUAL(e, a) MINUNITY_CHECK((long long)(e) == (long long)(a), #a " != " #e)
#define TEST_ASSERT_EQUAL_INT(e, a) TEST_ASSERT_EQUAL(e, a)
#define TEST_ASSERT_EQUAL_UINT(e, a) TEST_ASSERT_EQUAL(e, a)
#define TEST_ASSERT_EQUAL_UINT8(e, a) TEST_ASSERT_EQUAL(e, a)
#define TEST_ASSERT_EQUAL_UINT16(e, a) TEST_ASSERT_EQUAL(e, a)
#define TEST_ASSERT_EQUAL_UINT32(e, a) TEST_ASSERT_EQUAL(e, a)
#define TEST_ASSERT_EQUAL_HEX16(e, a) TEST_ASSERT_EQUAL(e, a)
// As Unity's: |expected - actual| <= delta.
#define TEST_ASSERT_INT_WITHIN(d, e, a)                                                 \
    MINUNITY_CHECK((long long)(a) - (long long)(e) <= (long long)(d) &&                 \
                       (long long)(e) - (long long)(a) <= (long long)(d),               \
                   #a " is not within " #d " of " #e)
// As Unity 2.6's UnityAssertEqualMemory: a length of 0 is an error ("You Asked
// Me To Compare Nothing, Which Was Pointless"), the same pointer passes, one
// null pointer fails. A stand-in that passed n == 0 would hide tests that fail
// under `pio test -e native`.
#define TEST_ASSERT_EQUAL_MEMORY(e, a, n)                                               \
    do {                                                                                \
        const void* e_ = (e);                                                           \
        const void* a_ = (a);                                                           \
        const size_t n_ = (n);                                                          \
        MINUNITY_CHECK(n_ != 0, "You Asked Me To Compare Nothing, Which Was Pointless"); \
        if (e_ == a_) break;                                                            \
        MINUNITY_CHECK(e_ != nullptr && a_ != nullptr, "one pointer is null");          \
        MINUNITY_CHECK(memcmp(e_, a_, n_) == 0, #a " differs from " #e);                \
    } while (0)
