#!/usr/bin/env bash
# Coverage-guided fuzzing of the file and config readers (cargo-fuzz, libFuzzer, ASan):
#
#   scripts/fuzz.sh smoke [TARGET...]   # 60 s per target (EMO_FUZZ_SECONDS); what the tests run
#   scripts/fuzz.sh long  [TARGET...]   # -runs: 10,000,000 for emo_load, 1,000,000 for the others
#   scripts/fuzz.sh build               # only build the targets
#
# Targets (fuzz/fuzz_targets/): emo_load (the .emo loader, CRC resealed), npz_dataset and
# hdf5_dataset (emo-train's dataset readers), config_toml (the TOML config layering). Each run
# starts from the committed seeds in fuzz/seeds/TARGET/ and writes what it learns to
# fuzz/corpus/TARGET/ (git-ignored; libFuzzer adds new inputs to the first folder it is given),
# so later runs continue from there. A crash, a timeout (-timeout=10 s), an allocation over
# 1 GB (-malloc_limit_mb=1024) or RSS over 2 GB (-rss_limit_mb=2048) is a finding: the input is
# saved to fuzz/artifacts/TARGET/ and the script exits 1 after running the other targets. Leaks
# are not findings. Logs: fuzz/target/logs/MODE-TARGET.log.
#
# Reproduce a finding: fuzz/target/x86_64-unknown-linux-gnu/release/TARGET fuzz/artifacts/TARGET/crash-...
# Environment: EMO_FUZZ_SECONDS (smoke, default 60), EMO_FUZZ_RUNS (long, overrides the counts),
# EMO_FUZZ_SANITIZER (address by default; none builds without ASan, faster and without the
# malloc limit), EMO_FUZZ_ARGS (extra libFuzzer flags).
#
# cargo-fuzz needs nightly compiler flags (-Zsanitizer, sanitizer coverage); on a stable
# toolchain RUSTC_BOOTSTRAP=1 unlocks them. The fuzz crate is its own workspace (fuzz/Cargo.toml)
# with its own target folder, fuzz/target/: the main workspace is untouched. The first build
# compiles emo-train and candle with instrumentation (about 19 minutes on 2 busy cores).
set -euo pipefail
cd "$(dirname "$0")/.."

mode="${1:-smoke}"
shift || true
all_targets=(emo_load npz_dataset hdf5_dataset config_toml)
if [ "$#" -gt 0 ]; then targets=("$@"); else targets=("${all_targets[@]}"); fi
case "$mode" in
    smoke | long | build) ;;
    *)
        echo "usage: scripts/fuzz.sh smoke|long|build [TARGET...]  (targets: ${all_targets[*]})" >&2
        exit 2
        ;;
esac

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "== cargo-fuzz missing: cargo install cargo-fuzz"
    cargo install cargo-fuzz
fi

sanitizer="${EMO_FUZZ_SANITIZER:-address}"
export RUSTC_BOOTSTRAP=1
# The fuzz crate's own target folder, whatever the caller's CARGO_TARGET_DIR says: cargo fuzz
# honours that variable, so with it set the instrumented binaries landed in the caller's folder
# and every target below was reported "not built".
export CARGO_TARGET_DIR="$PWD/fuzz/target"
echo "== building the fuzz targets (release, debug assertions and overflow checks, sanitizer: $sanitizer)"
build_start=$(date +%s)
mkdir -p fuzz/target/logs
# -O: optimised; -a: debug assertions and overflow checks stay on (an overflow is a finding).
# All targets in one cargo build: one instrumented emo-train shared by them.
if ! cargo fuzz build --fuzz-dir fuzz -O -a --sanitizer "$sanitizer" >fuzz/target/logs/build.log 2>&1; then
    grep -v '^ *Compiling ' fuzz/target/logs/build.log | tail -40 >&2
    echo "fuzz build failed (fuzz/target/logs/build.log)" >&2
    exit 1
fi
grep -E '^ *(warning|Finished)' fuzz/target/logs/build.log | sort | uniq -c | sed 's/^/  /' || true
echo "   built in $(($(date +%s) - build_start)) s"
[ "$mode" = build ] && exit 0

bin_dir=fuzz/target/x86_64-unknown-linux-gnu/release
export ASAN_OPTIONS="detect_leaks=0${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export RUST_BACKTRACE="${RUST_BACKTRACE:-1}"

# The last number matched by the extended regex $1 in file $2 (empty if none).
last_number() {
    { grep -a -oE "$1" "$2" || true; } | tail -n 1 | { grep -a -oE '[0-9]+$' || true; }
}

found=()
summary=()
total_start=$(date +%s)
for t in "${targets[@]}"; do
    bin="$bin_dir/$t"
    if [ ! -x "$bin" ]; then
        echo "no fuzz target binary $bin (unknown target or failed build)" >&2
        found+=("$t: not built")
        continue
    fi
    corpus="fuzz/corpus/$t"
    artifacts="fuzz/artifacts/$t"
    mkdir -p "$corpus" "$artifacts"
    args=(-rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10 -detect_leaks=0
        -print_final_stats=1 "-artifact_prefix=$artifacts/")
    if [ "$mode" = smoke ]; then
        args+=("-max_total_time=${EMO_FUZZ_SECONDS:-60}")
    else
        case "$t" in
            emo_load) runs=10000000 ;;
            *) runs=1000000 ;;
        esac
        args+=("-runs=${EMO_FUZZ_RUNS:-$runs}")
    fi
    case "$t" in
        npz_dataset | hdf5_dataset) dict=fuzz/dicts/dataset.dict ;;
        *) dict="fuzz/dicts/$t.dict" ;;
    esac
    [ -f "$dict" ] && args+=("-dict=$dict")
    # shellcheck disable=SC2206
    extra=(${EMO_FUZZ_ARGS:-})
    log="fuzz/target/logs/$mode-$t.log"
    echo "== $t: ${args[*]} ${extra[*]} $corpus fuzz/seeds/$t"
    start=$(date +%s.%N)
    set +e
    "$bin" "${args[@]}" "${extra[@]}" "$corpus" "fuzz/seeds/$t" >"$log" 2>&1
    rc=$?
    set -e
    secs=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
    # The log may hold raw input bytes (grep -a); a missing figure is "?", never an exit.
    execs=$(last_number 'stat::number_of_executed_units: *[0-9]+' "$log")
    if [ -z "$execs" ]; then # a crash ends the run before the final stats: the last status line
        execs=$(last_number '^#[0-9]+' "$log")
    fi
    execs=${execs:-0}
    rate=$(awk -v n="$execs" -v s="$secs" 'BEGIN { printf "%d", (s > 0 ? n / s : 0) }')
    rss=$(last_number 'stat::peak_rss_mb: *[0-9]+' "$log")
    [ -n "$rss" ] || rss=$(last_number 'rss: [0-9]+' "$log")
    corpus_n=$(find "$corpus" -type f | wc -l)
    cov=$(last_number ' cov: [0-9]+' "$log")
    if [ "$rc" -eq 0 ]; then
        result="nothing found"
    else
        what=$(grep -a -m1 -E '^==[0-9]+== ?ERROR|ERROR: libFuzzer|^thread .* panicked|ALARM|out-of-memory' \
            "$log" || echo "exit $rc")
        input=$(grep -a -o 'Test unit written to .*' "$log" | tail -1 | sed 's/Test unit written to //' || true)
        result="FOUND: ${what} -> ${input:-no input saved} (log $log)"
        found+=("$t: $result")
    fi
    line=$(printf '%-13s %10s execs in %6.1f s  %6s exec/s  cov %5s  corpus %5s  peak RSS %4s MB  %s' \
        "$t" "$execs" "$secs" "$rate" "${cov:-?}" "$corpus_n" "${rss:-?}" "$result")
    echo "   $line"
    summary+=("$line")
done

echo "== fuzz $mode: ${#targets[@]} targets in $(($(date +%s) - total_start)) s (after the build)"
printf '   %s\n' "${summary[@]}"
if [ "${#found[@]}" -gt 0 ]; then
    echo "== FINDINGS:" >&2
    printf '   %s\n' "${found[@]}" >&2
    exit 1
fi
echo "== nothing found"
