// Checks the Unity stand-in against the Unity 2.6 behaviour the native tests
// depend on: a test that real Unity fails must fail here too. Built and run by
// `make -C firmware test` only (this folder is not a PlatformIO test suite).
#include <stdio.h>

#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

namespace {
const unsigned char kBytes[4] = {1, 2, 3, 4};
const unsigned char kOther[4] = {1, 2, 3, 5};

void compare_nothing() { TEST_ASSERT_EQUAL_MEMORY(kBytes, kOther, 0); }
void compare_different() { TEST_ASSERT_EQUAL_MEMORY(kBytes, kOther, 4); }
void compare_null() { TEST_ASSERT_EQUAL_MEMORY(kBytes, nullptr, 4); }
void compare_equal() { TEST_ASSERT_EQUAL_MEMORY(kBytes, kOther, 3); }
void compare_same_pointer() { TEST_ASSERT_EQUAL_MEMORY(kBytes, kBytes, 4); }
void equal_mismatch() { TEST_ASSERT_EQUAL(1, 2); }

// Runs one test and reports whether it failed.
bool fails(void (*fn)(), const char* name) {
    const int before = minunity::state().failures;
    minunity::State& s = minunity::state();
    s.current = name;
    s.current_failed = false;
    fn();
    if (s.current_failed) ++s.failures;
    return minunity::state().failures > before;
}
}  // namespace

int main() {
    struct Case {
        void (*fn)();
        const char* name;
        bool must_fail;
    } cases[] = {
        {compare_nothing, "zero-length memory compare", true},
        {compare_different, "differing memory", true},
        {compare_null, "null actual pointer", true},
        {compare_equal, "equal memory", false},
        {compare_same_pointer, "same pointer", false},
        {equal_mismatch, "TEST_ASSERT_EQUAL mismatch", true},
    };
    printf("(the FAIL lines below are expected: each checks that the stand-in fails)\n");
    int wrong = 0;
    for (const Case& c : cases) {
        if (fails(c.fn, c.name) != c.must_fail) {
            printf("minunity selftest: '%s' should %s\n", c.name, c.must_fail ? "fail" : "pass");
            ++wrong;
        }
    }
    printf("minunity selftest: %s\n", wrong ? "FAIL" : "OK");
    return wrong ? 1 : 0;
}
