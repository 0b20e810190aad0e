#!/usr/bin/env bash
# Runs one libFuzzer harness of tests/fuzz for a bounded time:
#   bash bench/fuzz.sh HARNESS SECONDS      (HARNESS: json_request, proto_request, http_request)
# Builds it with clang-14, ASan and UBSan under build-fuzz/, fuzzes from the kept corpus
# (tests/fuzz/corpus/HARNESS) in a scratch copy, with tests/fuzz/HARNESS.dict if there is one,
# writes any crash to tests/fuzz/crashes/HARNESS/ (commit it: ctest -L fuzz replays it from then
# on), and replaces the kept corpus with a minimal one (-merge=1 into an empty directory) that
# covers the edges the kept corpus and the new inputs cover. Needs clang-14 and libfuzzer-14-dev
# (installed if missing, as root).
set -euo pipefail
cd "$(dirname "$0")/.."
harness=${1:?usage: bash bench/fuzz.sh HARNESS SECONDS}
seconds=${2:?usage: bash bench/fuzz.sh HARNESS SECONDS}
[ -f "tests/fuzz/${harness}_fuzz.cc" ] || { echo "no harness tests/fuzz/${harness}_fuzz.cc" >&2; exit 2; }

for p in clang-14 libfuzzer-14-dev libclang-rt-14-dev; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ -n "${missing[*]:-}" ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}"
fi

build=build-fuzz
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
CC=clang-14 CXX=clang++-14 cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DRADALIGN_FUZZ=ON -DRADALIGN_BUILD_BENCH=OFF -DPython3_EXECUTABLE=/usr/bin/python3 \
  "${launcher[@]}" >/dev/null
cmake --build "$build" -j2 --target "${harness}_fuzzer"

fuzzer=$build/tests/fuzz/${harness}_fuzzer
kept=tests/fuzz/corpus/$harness
crashes=tests/fuzz/crashes/$harness
work=$build/corpus/$harness
merged=$build/merged/$harness
mkdir -p "$work" "$crashes"
cp -n "$kept"/* "$work"/ 2>/dev/null || true
dict=()
if [ -f "tests/fuzz/$harness.dict" ]; then dict=(-dict="tests/fuzz/$harness.dict"); fi
status=0
"$fuzzer" "$work" "${dict[@]}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
  -max_len=65536 -print_final_stats=1 -artifact_prefix="$crashes/" || status=$?
rm -rf "$merged" && mkdir -p "$merged"
# Edges only, not their hit counts: the same coverage in a few hundred files rather than ~550.
"$fuzzer" -merge=1 -use_counters=0 "$merged" "$kept" "$work" 2>&1 | tail -n 1
if [ -n "$(ls -A "$merged")" ]; then rm -rf "$kept" && mv "$merged" "$kept"; fi
rmdir "$crashes" 2>/dev/null || true
exit $status
