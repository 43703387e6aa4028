#!/usr/bin/env bash
# The C ABI's tests in C and C++, as scripts/test.sh runs them:
#   1. the emo-ffi libraries and the fixture (the Rust API's answers) into target/c-tests;
#   2. predict.c (C11), misuse.c (C11) and threads.cpp (C++17), compiled against include/emo.h
#      with -Wall -Wextra -Werror and linked with libemo_ffi.a, run plain, under
#      AddressSanitizer + UBSan, and under valgrind (0 errors, no definite or possible leaks);
#   3. the MuJoCo plugin library and its 1000-step test, plain and under ASan + UBSan
#      (needs third_party/mujoco, from scripts/setup-mujoco.sh; skipped with a note without it).
# Usage: tests/c/run.sh   (from anywhere; CC, CXX override the compilers)
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT="$PWD"

CC="${CC:-cc}"
CXX="${CXX:-c++}"
OUT=target/c-tests
FIXTURE="$OUT/fixture"
MUJOCO=third_party/mujoco
mkdir -p "$OUT"

# The library target itself: building only the example makes the rlib, not libemo_ffi.a.
cargo build -q -p emo-ffi
cargo build -q -p emo-ffi --example fixture
cargo run -q -p emo-ffi --example fixture -- "$FIXTURE"
LIB=${CARGO_TARGET_DIR:-target}/debug/libemo_ffi.a  # where cargo builds it, as scripts/kill-resume.sh
# What a Rust static library needs from the system on Linux.
SYSLIBS=(-lpthread -ldl -lm)
WARN=(-Wall -Wextra -Werror -Iinclude -Itests/c -g)
SAN=(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)

build() { # build NAME SOURCE [extra flags...]
    local name=$1 src=$2
    shift 2
    case "$src" in
        *.c) "$CC" -std=c11 "${WARN[@]}" "$@" "$src" "$LIB" "${SYSLIBS[@]}" -o "$OUT/$name" ;;
        *) "$CXX" -std=c++17 "${WARN[@]}" "$@" "$src" "$LIB" "${SYSLIBS[@]}" -o "$OUT/$name" ;;
    esac
}

for t in predict.c misuse.c threads.cpp; do
    name="${t%.*}_${t##*.}"
    build "$name" "tests/c/$t"
    build "${name}_san" "tests/c/$t" "${SAN[@]}"
    echo "-- $t"
    "$OUT/$name" "$FIXTURE"
    echo "-- $t under ASan + UBSan"
    "$OUT/${name}_san" "$FIXTURE"
done

if command -v valgrind >/dev/null 2>&1; then
    for t in predict_c misuse_c threads_cpp; do
        echo "-- $t under valgrind"
        valgrind -q --error-exitcode=1 --leak-check=full --errors-for-leak-kinds=definite,possible \
            "$OUT/$t" "$FIXTURE"
    done
else
    echo "valgrind is not installed (.ci/run installs it): the valgrind runs are required" >&2
    exit 1
fi

if [[ -e "$MUJOCO/lib/libmujoco.so" ]]; then
    MJ=(-I"$MUJOCO/include" -L"$MUJOCO/lib" -lmujoco -Wl,-rpath,"$PWD/$MUJOCO/lib")
    PLUGIN="$OUT/libemo_mujoco_plugin.so"
    # The plugin carries emo-ffi inside it (static library): it needs nothing but libmujoco.
    "$CXX" -std=c++17 "${WARN[@]}" -shared -fPIC emo-ffi/plugin/emo_plugin.cc -o "$PLUGIN" "$LIB" \
        "${MJ[@]}" "${SYSLIBS[@]}"
    "$CXX" -std=c++17 "${WARN[@]}" tests/c/plugin.cpp -o "$OUT/plugin" "$LIB" "${MJ[@]}" "${SYSLIBS[@]}"
    "$CXX" -std=c++17 "${WARN[@]}" "${SAN[@]}" tests/c/plugin.cpp -o "$OUT/plugin_san" "$LIB" "${MJ[@]}" \
        "${SYSLIBS[@]}"
    # The README's C++ control loop, exactly as printed there.
    awk '/^## Using the C ABI/ {on = 1} on && /^```cpp/ {code = 1; next} code && /^```/ {exit} code' README.md \
        > "$OUT/readme_control.cpp"
    "$CXX" -std=c++17 "${WARN[@]}" "$OUT/readme_control.cpp" -o "$OUT/readme_control" "$LIB" "${MJ[@]}" "${SYSLIBS[@]}"
    echo "-- the README's C++ control loop"
    # From $OUT: MuJoCo logs the task file's deprecation warning to MUJOCO_LOG.TXT in the cwd.
    # It exits 1 if a query is refused; its last line must report all 200 steps.
    control=$(cd "$OUT" && ./readme_control fixture/model.emo "$ROOT/$MUJOCO/assets/half_cheetah.xml")
    echo "$control"
    grep -Eq '^x = -?[0-9]+[.][0-9]+ after 200 steps, mean u = [0-9]+[.][0-9]+$' <<< "$control"
    echo "-- MuJoCo plugins: half_cheetah.xml, 1000 steps"
    "$OUT/plugin" "$PLUGIN" "$MUJOCO/assets/half_cheetah.xml" "$FIXTURE"
    echo "-- MuJoCo plugins under ASan + UBSan"
    "$OUT/plugin_san" "$PLUGIN" "$MUJOCO/assets/half_cheetah.xml" "$FIXTURE"
else
    echo "-- MuJoCo plugins: skipped, $MUJOCO is missing (run scripts/setup-mujoco.sh)"
fi
echo "C ABI tests passed"
