#!/usr/bin/env bash
# Every test of the project: the README's test command, and what .ci/run calls.
set -euo pipefail
cd "$(dirname "$0")/.."

# What the tests need besides Rust, checked before anything builds: Python's h5py (a written
# HDF5 file is read back with it), pip and unzip (scripts/setup-mujoco.sh fetches MuJoCo as a
# wheel), gcc, g++ and valgrind (the C ABI's tests). h5py is installed with pip when missing;
# the rest are system packages, named in one line (.ci/run installs them with apt-get). Slurm
# (slurmctld, slurmd, munge) is installed by scripts/slurm-local.sh itself, with apt-get.
if ! python3 -c "import h5py" >/dev/null 2>&1; then
    echo "== h5py missing: pip install --user h5py"
    python3 -m pip install -q --user h5py 2>/dev/null \
        || python3 -m pip install -q --user --break-system-packages h5py 2>/dev/null || true
fi
missing=()
python3 -c "import h5py" >/dev/null 2>&1 || missing+=("h5py (pip install --user h5py)")
python3 -m pip --version >/dev/null 2>&1 || missing+=("pip (apt-get install python3-pip)")
for tool in unzip gcc g++ valgrind; do
    command -v "$tool" >/dev/null 2>&1 || missing+=("$tool (apt-get install $tool)")
done
if [ "${#missing[@]}" -gt 0 ]; then
    printf 'scripts/test.sh needs: %s\n' "$(IFS=,; echo "${missing[*]}")" | sed 's/,/, /g' >&2
    exit 2
fi

echo "== MuJoCo 3.17.0 and the Gymnasium task files into third_party/mujoco (fast when done)"
./scripts/setup-mujoco.sh

echo "== unit, integration and doc tests (all crates, all targets; emo-train has MuJoCo on)"
cargo test --workspace --all-targets
cargo test --workspace --doc

echo "== emo-env on MuJoCo: Gymnasium v4 parity, the tasks' tests"
cargo test -p emo-env --features mujoco

echo "== emo-env without MuJoCo: its Pendulum, and a MuJoCo task refused by name"
cargo test -p emo-env --test pendulum

echo "== emo-train without MuJoCo (--no-default-features) still builds"
cargo check -p emo-train --no-default-features --all-targets

echo "== pipeline killed with SIGKILL at 10 moments and resumed: the same bytes 10 of 10"
./scripts/kill-resume.sh 10

echo "== C ABI: C11/C++17 tests against include/emo.h, ASan + UBSan, valgrind, MuJoCo plugins"
./tests/c/run.sh

echo "== Slurm: a two-run sweep as a job array on a single-node Slurm equals the local --jobs 2 sweep"
./scripts/slurm-local.sh up
./tests/slurm/run.sh

echo "== no_std consumer: emo-core linked with no std and no alloc"
cargo build --manifest-path tests/no-std-canary/Cargo.toml --target-dir target/no-std-canary

echo "== emo-core for a bare-metal target (thumbv7em-none-eabihf)"
if rustup target list --installed 2>/dev/null | grep -qx thumbv7em-none-eabihf \
    || rustup target add thumbv7em-none-eabihf >/dev/null 2>&1; then
    cargo build -p emo-core --target thumbv7em-none-eabihf --target-dir target/no-std-canary
else
    echo "   (target not installable here; the no_std consumer above is the check)"
fi

echo "== fuzzing: 60 s of each reader (cargo-fuzz; scripts/fuzz.sh long for the long runs)"
./scripts/fuzz.sh smoke

echo "== lints"
cargo fmt --all --check
cargo clippy --workspace --all-targets -- -D warnings
cargo clippy -p emo-env --all-targets --features mujoco -- -D warnings
cargo clippy -p emo-train --all-targets --no-default-features -- -D warnings
cargo clippy --manifest-path tests/no-std-canary/Cargo.toml --target-dir target/no-std-canary -- -D warnings

echo "== all tests passed"
