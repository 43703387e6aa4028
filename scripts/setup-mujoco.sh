#!/usr/bin/env bash
# Puts MuJoCo and the Gymnasium v4 task files where the `mujoco` feature of emo-env finds them:
#   third_party/mujoco/lib/libmujoco.so.3.17.0 (+ libmujoco.so symlink)
#   third_party/mujoco/include/mujoco/*.h
#   third_party/mujoco/assets/{half_cheetah,hopper,walker2d}.xml
# Both come from PyPI wheels (mujoco, gymnasium), fetched with pip and unzipped: no system-wide
# install, and no Python is needed afterwards. Idempotent: a stamp file naming the versions makes a
# second run return at once. MUJOCO_DIR overrides the destination.
set -euo pipefail
cd "$(dirname "$0")/.."

MUJOCO_VERSION=3.17.0
GYMNASIUM_VERSION=1.2.2
DEST="${MUJOCO_DIR:-third_party/mujoco}"
STAMP="$DEST/.installed"
WANT="mujoco $MUJOCO_VERSION, gymnasium $GYMNASIUM_VERSION assets"

if [[ -f "$STAMP" && "$(cat "$STAMP")" == "$WANT" && -e "$DEST/lib/libmujoco.so" ]]; then
    echo "MuJoCo $MUJOCO_VERSION already in $DEST"
    exit 0
fi

for tool in unzip; do
    command -v "$tool" >/dev/null || { echo "setup-mujoco: '$tool' is needed" >&2; exit 1; }
done
PIP=()
if command -v pip3 >/dev/null; then PIP=(pip3)
elif command -v python3 >/dev/null && python3 -m pip --version >/dev/null 2>&1; then PIP=(python3 -m pip)
else echo "setup-mujoco: pip is needed to fetch the mujoco and gymnasium wheels" >&2; exit 1
fi

TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

# The wheel's libmujoco does not depend on the Python version; pinning platform and ABI makes the
# download the same whatever Python runs pip. 3.17.0 ships manylinux_2_28 wheels only.
"${PIP[@]}" download --quiet --no-deps --only-binary=:all: \
    --platform manylinux_2_28_x86_64 --python-version 311 --implementation cp --abi cp311 \
    -d "$TMP" "mujoco==$MUJOCO_VERSION"
"${PIP[@]}" download --quiet --no-deps --only-binary=:all: -d "$TMP" "gymnasium==$GYMNASIUM_VERSION"

unzip -qo "$TMP"/mujoco-"$MUJOCO_VERSION"-*.whl \
    "mujoco/libmujoco.so.$MUJOCO_VERSION" 'mujoco/include/mujoco/*' -d "$TMP/mj"
unzip -qo "$TMP"/gymnasium-"$GYMNASIUM_VERSION"-*.whl \
    'gymnasium/envs/mujoco/assets/half_cheetah.xml' \
    'gymnasium/envs/mujoco/assets/hopper.xml' \
    'gymnasium/envs/mujoco/assets/walker2d.xml' -d "$TMP/gym"

rm -rf "$DEST"
mkdir -p "$DEST/lib" "$DEST/include" "$DEST/assets"
cp "$TMP/mj/mujoco/libmujoco.so.$MUJOCO_VERSION" "$DEST/lib/"
# The wheel has no unversioned name; the linker looks for libmujoco.so (-lmujoco).
ln -s "libmujoco.so.$MUJOCO_VERSION" "$DEST/lib/libmujoco.so"
cp -r "$TMP/mj/mujoco/include/mujoco" "$DEST/include/"
cp "$TMP"/gym/gymnasium/envs/mujoco/assets/*.xml "$DEST/assets/"
echo "$WANT" >"$STAMP"
echo "MuJoCo $MUJOCO_VERSION and the Gymnasium $GYMNASIUM_VERSION task files are in $DEST"
