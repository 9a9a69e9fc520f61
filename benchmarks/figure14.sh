#!/usr/bin/env bash
# The paper's Figure 14, ours: epsilon-greedy alone and with shaping, on the same budget, in one
# command. Trains configs/low_level.yaml and configs/low_level_shaping.yaml side by side for
# UPDATES updates each, then evaluates both last checkpoints (10 trials, seed 0), writes each
# run's plots (trials.png is Figure 14) and prints the two runs' table (benchmarks/compare_runs.py).
#
#   bash benchmarks/figure14.sh OUT_DIR [UPDATES] [--set KEY=VALUE ...]
#
# The --set overrides apply to both runs (e.g. --set env.control_hz=100). DEMOS=FILE gives the
# shaping run a demonstration file (python -m mjxwalk.demos) instead of recording its own.
# EVAL_S caps each evaluation trial (simulated seconds, default 60). PYTHON picks the interpreter.
# OUT_DIR must not exist yet: nothing is overwritten.
set -u
out=${1:?usage: figure14.sh OUT_DIR [UPDATES] [--set KEY=VALUE ...]}
shift
updates=2000
if [ $# -gt 0 ] && [ "${1#--}" = "$1" ]; then
    updates=$1
    shift
fi
py=${PYTHON:-python}
if [ -e "$out" ]; then
    echo "figure14.sh: error: $out exists; name a new folder" >&2
    exit 2
fi
mkdir -p "$out"
demos=()
[ -n "${DEMOS:-}" ] && demos=(--set "shaping.demo_file=$DEMOS")

"$py" -m mjxwalk.train --config configs/low_level.yaml --run-dir "$out/epsilon" \
    --set "train.total_updates=$updates" "$@" > "$out/epsilon.log" 2>&1 &
epsilon=$!
"$py" -m mjxwalk.train --config configs/low_level_shaping.yaml --run-dir "$out/shaping" \
    --set "train.total_updates=$updates" "${demos[@]}" "$@" > "$out/shaping.log" 2>&1 &
shaping=$!
failed=0
wait $epsilon || { failed=1; echo "figure14.sh: the epsilon run failed: $out/epsilon.log" >&2; }
wait $shaping || { failed=1; echo "figure14.sh: the shaping run failed: $out/shaping.log" >&2; }
[ $failed = 0 ] || exit 1

for run in epsilon shaping; do
    "$py" -m mjxwalk.evaluate --run-dir "$out/$run" --episodes 10 --seed 0 --max-seconds "${EVAL_S:-60}" \
        --json "$out/eval_$run.json" --plots "$out/plots_$run" > "$out/eval_$run.txt" 2>&1 ||
        { echo "figure14.sh: evaluating $run failed: $out/eval_$run.txt" >&2; exit 1; }
    grep "^summary:" "$out/eval_$run.txt"
done
"$py" benchmarks/compare_runs.py "$out/epsilon" "$out/shaping" --json "$out/table.json" |
    tee "$out/table.md"
