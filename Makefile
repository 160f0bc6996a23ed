# Thin wrapper over CMake. `make test` and `make demo` set everything up from a fresh clone.
BUILD_DIR ?= build
BUILD_TYPE ?= Release
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
CMAKE_FLAGS ?=

.PHONY: all deps configure build test bench demo demo-ur fuzz format tidy clean

all: build

deps:
	./scripts/install-deps.sh

$(BUILD_DIR)/CMakeCache.txt:
	cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) $(CMAKE_FLAGS)

configure: deps $(BUILD_DIR)/CMakeCache.txt

build: configure
	cmake --build $(BUILD_DIR) -j$(JOBS)

test: build
	cd $(BUILD_DIR) && ctest --output-on-failure -j$(JOBS) --timeout 900

bench: build
	./scripts/run-benchmarks.sh $(BUILD_DIR)

# BACKEND=ur runs demo-ur: the same job over the UR protocols against the emulated cell.
BACKEND ?= twin
demo: build
	@if [ "$(BACKEND)" = ur ]; then ./scripts/demo-ur.sh $(BUILD_DIR); else ./scripts/demo.sh $(BUILD_DIR); fi

demo-ur: build
	./scripts/demo-ur.sh $(BUILD_DIR)

# Every libFuzzer target for FUZZ_SECONDS each, in a clang-only build (TWINSERT_BUILD_FUZZ); the
# corpora grow in build-fuzz/runs/<target>/corpus across runs. `make test` runs them for 15 s.
FUZZ_SECONDS ?= 60
FUZZ_TARGETS := $(shell awk '!/^\#/ && NF == 3 {print $$2 ":" $$3}' cmake/fuzz-targets.txt)
fuzz: deps
	cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=Debug -DTWINSERT_BUILD_FUZZ=ON
	cmake --build build-fuzz -j$(JOBS)
	@status=0; for t in $(FUZZ_TARGETS); do bin=$${t%%:*}; \
	  FUZZ_SEED=0 FUZZ_KEEP_CORPUS=1 ./cmake/run_fuzzer.sh build-fuzz/$$bin $${t#*:} \
	    build-fuzz/runs/$$(basename $$bin) $(FUZZ_SECONDS) || status=1; done; exit $$status

format:
	git ls-files '*.cpp' '*.hpp' | xargs clang-format -i

tidy: configure
	git ls-files '*.cpp' | xargs clang-tidy -p $(BUILD_DIR) --quiet

clean:
	rm -rf $(BUILD_DIR)
