#!/usr/bin/env bash
# Cross-check isph-io output with h5py and VTK's vtkHDFReader.
#
# Usage: crates/isph-io/tests/python/run.sh [VENV_DIR]   (default: target/venv-io)
#
# Creates (or reuses) a Python venv with h5py, vtk and numpy from PyPI,
# writes sample files with the `write_samples` example, and runs
# test_readers.py on them. Run from anywhere; paths are relative to the
# workspace root. Honours CARGO_TARGET_DIR and PYTHON (default python3).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
venv="${1:-$root/target/venv-io}"
python="${PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check h5py vtk numpy

out="$(mktemp -d "${TMPDIR:-/tmp}/isph-io-samples.XXXXXX")"
trap 'rm -rf "$out"' EXIT

cd "$root"
cargo run --quiet -p isph-io --example write_samples -- "$out"
"$venv/bin/python" "$here/test_readers.py" "$out"

# End to end: snapshots of a real (short) solver run.
run="$out/run"
cargo run --quiet --release -p isph-driver --bin isph -- run cases/poiseuille/case.ron \
    --set resolution=20 --set t_end=0.05 --set 'analysis.times=[0.01]' \
    --set output.snapshot_interval=0.025 --set output.compression=4 --out "$run" --quiet
"$venv/bin/python" "$here/test_solver_output.py" "$run"
