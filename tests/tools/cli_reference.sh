#!/bin/sh
# The CLI's results on tests/data/scenes/small_pour.json, which the C and Python clients of
# the C API compare theirs against (ctest fixture "c_api_reference", tests/tools/CMakeLists.txt).
# Usage: cli_reference.sh DECANT FRAME_DUMP SCENE DIR
# One thread, so that the run is the one the clients' single-thread contexts repeat (the
# engine and optimizer are bitwise thread-count independent; one thread also keeps this
# fixture from crowding a shared machine).
set -eu
decant=$1 dump=$2 scene=$3 dir=$4
rm -rf "$dir"
mkdir -p "$dir"
run() { "$decant" --threads 1 --quiet "$@"; }
# 20 steps with the source held still at q_1: frames 0, 10, 20.
run simulate "$scene" --steps 20 --every 10 --out "$dir/still" > "$dir/still.json"
"$dump" "$dir/still/frame_000000.vdb" > "$dir/still/frame_000000.txt"
"$dump" "$dir/still/frame_000020.vdb" > "$dir/still/frame_000020.txt"
# The loop up to the simulation of Q_C2: trajectory_k02.csv is Q_C2 (what the two
# initialization passes alone give), trajectory.csv the same as the final one.
run plan "$scene" --max-iterations 0 --no-frames --out "$dir/plan" > "$dir/plan.json"
# The planned trajectory simulated again, with surfaces and solids (for decant render).
run simulate "$scene" --trajectory "$dir/plan/trajectory.csv" --every 40 --surface --out "$dir/pour" > "$dir/pour.json"
echo "cli_reference: done in $dir"
