# Host-side builds of the firmware: native unit tests, the ESP8266 cross-compile
# check, the software-in-the-loop binary and the recorded test data.
# Called from the top-level Makefile as `make -C firmware <target>`.
# (The chip images themselves are built by PlatformIO: see platformio.ini.)

CXX       ?= g++
XCXX      := xtensa-lx106-elf-g++
XSIZE     := xtensa-lx106-elf-size
BUILD     := build
LIB_SRC   := lib/rssilink/src
LIB_CPP   := $(wildcard $(LIB_SRC)/*.cpp)
LIB_H     := $(wildcard $(LIB_SRC)/*.h) include/defaults.h
WARN      := -Wall -Wextra -Werror
HOSTFLAGS := -std=c++17 $(WARN) -O2 -Iinclude -I$(LIB_SRC)
XFLAGS    := -std=c++17 -Os -mlongcalls -fno-exceptions -fno-rtti $(WARN) -Iinclude -I$(LIB_SRC)
PY        ?= python3
SIL       := $(BUILD)/sil/rssi_sil
VECGEN    := $(BUILD)/sil/make_vectors
TESTS     := $(BUILD)/test/minunity_selftest $(BUILD)/test/test_link $(BUILD)/test/test_apps \
             $(BUILD)/test/test_gyro
DATA      := ../tests/data
VECTORS   := ../tests/vectors

.PHONY: test glue-check cross sil test-data fuzz clean

# ---- native unit tests (the same files `pio test -e native` runs with Unity),
# then the Arduino glue of every role type-checked against the SDK's declarations
test: $(TESTS) glue-check
	@set -e; for t in $(TESTS); do echo "== $$t"; ./$$t; done

# The example secrets are refused unless a build says it is a bench test; this
# check is one (nothing it compiles is ever flashed). The OTA hash is a stand-in
# for what firmware/tools/ota_password.py derives from RSSI_OTA_PASSWORD.
GLUE_FLAGS := -std=c++17 $(WARN) -fsyntax-only -Itest/arduino_stubs -I$(BUILD)/glue -Iinclude \
              -I$(LIB_SRC) -DRSSI_BENCH_SECRETS=1 \
              -DOTA_PASSWORD_MD5='"00000000000000000000000000000000"' 

glue-check: $(wildcard src/*/*.cpp src/*/*.h test/arduino_stubs/*.h) $(LIB_H)
	@mkdir -p $(BUILD)/glue
	@cp include/secrets.example.h $(BUILD)/glue/secrets.h
	@set -e; for id in 0 1 5; do for ota in 0 1; do \
	    $(CXX) $(GLUE_FLAGS) -DNODE_ID=$$id -DWITH_OTA=$$ota src/node/main.cpp; done; done
	@$(CXX) $(GLUE_FLAGS) src/coordinator/main.cpp
	@$(CXX) $(GLUE_FLAGS) -DWAP_BSSID='{1,2,3,4,5,6}' src/coordinator/main.cpp
	@$(CXX) $(GLUE_FLAGS) -DWAP_BSSID='{1,2,3,4,5,6}' -DNODE_ID=2 src/node/main.cpp
	@$(CXX) $(GLUE_FLAGS) -DNODE_ID=0 -DWITH_GYRO=1 src/node/main.cpp
	@$(CXX) $(GLUE_FLAGS) -DNODE_ID=0 -DWITH_GYRO=1 -DWITH_OTA=1 src/node/main.cpp
	@! $(CXX) $(GLUE_FLAGS) -DNODE_ID=1 -DWITH_GYRO=1 src/node/main.cpp 2>/dev/null || \
	    { echo "glue-check: a reference node with WITH_GYRO was not refused"; exit 1; }
	@$(CXX) $(GLUE_FLAGS) src/wap/main.cpp
	@! $(CXX) $(filter-out -DRSSI_BENCH_SECRETS=1,$(GLUE_FLAGS)) src/wap/main.cpp 2>/dev/null || \
	    { echo "glue-check: the example secrets were not refused without RSSI_BENCH_SECRETS"; exit 1; }
	@echo "== glue of node (ids 0 1 5, with/without OTA, pinned BSSID, gyro), coordinator, wap: type-checks;"
	@echo "   the example secrets are refused without RSSI_BENCH_SECRETS"

$(BUILD)/test/minunity_selftest: test/minunity/selftest.cpp test/minunity/unity.h
	@mkdir -p $(@D)
	$(CXX) $(HOSTFLAGS) -Itest/minunity $< -o $@

$(BUILD)/test/%: test/%/test_main.cpp test/minunity/unity.h $(LIB_CPP) $(LIB_H) $(wildcard test/support/*.h)
	@mkdir -p $(@D)
	$(CXX) $(HOSTFLAGS) -Itest/minunity -Itest/support $< $(LIB_CPP) -o $@

# ---- the portable library compiled for the real chip; prints its code size
cross:
	@if ! command -v $(XCXX) >/dev/null 2>&1; then \
	    echo "firmware cross-compile skipped: $(XCXX) not installed (apt install gcc-xtensa-lx106 picolibc-xtensa-lx106-elf)"; \
	    exit 0; fi; \
	set -e; mkdir -p $(BUILD)/xtensa; \
	for f in $(LIB_CPP); do \
	    $(XCXX) $(XFLAGS) -c $$f -o $(BUILD)/xtensa/$$(basename $$f .cpp).o; done; \
	$(XSIZE) -t $(BUILD)/xtensa/*.o; \
	$(XCXX) $(XFLAGS) -c tools/xtensa_ram.cpp -o $(BUILD)/xtensa_ram.o; \
	xtensa-lx106-elf-nm -S -t d --size-sort $(BUILD)/xtensa_ram.o | \
	    awk '{ printf "RAM %-26s %6d bytes\n", $$4, $$2 + 0 }'

# ---- software in the loop: the same node/coordinator sources on a host HAL
sil: $(SIL)

# sil/world: the simulated world (WAP, radio medium, clocks, UART, faults, attacker);
# sil/hal: the HAL adapters that run the real apps on the world's boards.
SIL_MAIN := sil/main.cpp $(wildcard sil/world/*.cpp) $(wildcard sil/hal/*.cpp)

$(SIL): $(SIL_MAIN) $(wildcard sil/world/*.h sil/hal/*.h) $(LIB_CPP) $(LIB_H)
	@mkdir -p $(@D)
	$(CXX) $(HOSTFLAGS) -Isil/world -Isil/hal $(SIL_MAIN) $(LIB_CPP) -o $@ -lutil

$(VECGEN): sil/make_vectors.cpp $(LIB_CPP) $(LIB_H)
	@mkdir -p $(@D)
	$(CXX) $(HOSTFLAGS) $< $(LIB_CPP) -o $@

# ---- recorded streams and golden vectors, byte for byte from the sources
# The trace and every option are fixed here, so the same sources give the same bytes.
STREAM_TRACE := $(BUILD)/sil/stream_trace.csv
FAULTS := --radio-loss 0.02 --radio-dup 0.01 --node-reboot 2@12.5 --wap-loss 20:26:11 \
          --serial-corrupt 0.01 --hello-request 5 --coord-stall 33:33.5

test-data: $(SIL) $(VECGEN)
	$(VECGEN) $(VECTORS)
	$(PY) sil/make_trace.py --out $(STREAM_TRACE) --seconds 40 --seed 7
	$(SIL) --trace $(STREAM_TRACE) --duration 40 --seed 1 --out $(DATA)/coordinator_clean.raw \
	    --summary-json $(VECTORS)/coordinator_clean.summary.json 2>/dev/null
	$(SIL) --trace $(STREAM_TRACE) --duration 40 --seed 2 $(FAULTS) --out $(DATA)/coordinator_faults.raw \
	    --summary-json $(VECTORS)/coordinator_faults.summary.json 2>/dev/null
	@ls -l $(DATA)/*.raw

# ---- 10^6 mutations per link through the C++ decoders (not part of `test`: a
# benchmark-style run of about a minute, with AddressSanitizer and UBSan)
FUZZ := $(BUILD)/bench/fuzz_decoder
FUZZ_N ?= 1000000
$(FUZZ): bench/fuzz_decoder.cpp $(LIB_CPP) $(LIB_H)
	@mkdir -p $(@D)
	$(CXX) -std=c++17 $(WARN) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
	    -Iinclude -I$(LIB_SRC) $< $(LIB_CPP) -o $@

fuzz: $(FUZZ)
	./$(FUZZ) $(FUZZ_N)

clean:
	rm -rf $(BUILD)
