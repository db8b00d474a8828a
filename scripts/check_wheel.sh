#!/usr/bin/env bash
# Build the wheel, install it (not editable) into a fresh venv, and run one evaluation from another
# folder: what `pip install .` gives a user must work outside the source tree.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
mkdir "$work/src"  # build from a copy: setuptools leaves build/ beside the sources
tar -C "$root" --exclude=./.venv --exclude=./build --exclude=./dist --exclude=./.git --exclude=./runs -cf - . \
    | tar -C "$work/src" -xf -
"$work/venv/bin/pip" wheel -q --no-deps -w "$work/dist" "$work/src"
"$work/venv/bin/pip" install -q -c "$root/constraints.txt" "$work"/dist/*.whl
cd "$work"
"$work/venv/bin/lf-evaluate" --policy neurorobust,ppo --scenario paper --quiet --out "$work/results" --figures none
test -s "$work/results/leaderboard.md"
"$work/venv/bin/lf-train" --help > /dev/null
echo "wheel check passed: $(ls "$work"/dist)"
