#!/usr/bin/env bash
# The GPU runs of benchmarks/RESULTS.md, one stage per command, on any machine with a GPU.
#
#   bash benchmarks/device_session.sh STAGE [OUT_DIR]
#
# OUT_DIR (default: $OUT) receives everything a stage produces: logs, JSONs, versions.txt, the
# GPU's use every 15 s, and run folders as one tar each (without the replay memory or the env
# states). Stages:
#
#   train     the Figure 14 pair (low level, epsilon-greedy and shaping) and the high level,
#             side by side, for TRAIN_S s
#   bench     benchmarks/updates_per_second.py and benchmarks/studies/sharding_overhead.py
#   resume    more high-level updates for RESUME_S s, from the train stage's run
#   walk      configs/low_level_walk.yaml for TRAIN_S s (resumed from the tar WALK_TGZ names, if
#             any), then 100 trials at 5 m
#             (EVAL_GOAL m; EVAL_EXTRA adds flags, e.g. "--goal-sight 3"); EXPORT_ALL=1 also
#             exports every kept checkpoint (curve.tgz)
#   ablation  benchmarks/low_level_ablation.py, ROW_S s a row (ROWS picks them, in order: 0-10
#             the ladder, 11-13 beyond); each row comes back as a run tar
#   stress    benchmarks/stepgen_stress.py: N sequences of L random legal high-level actions per
#             VARIANTS
#   high      the high level for TRAIN_S s, then 100 goals with and without the safeguard
#   one       bench at 4,096 envs (BENCH_S 230 s), then the Figure 14 pair alone (TRAIN_S 260 s;
#             HIGH=1 adds the high level)
#   physics   the physics baseline, its profile, the levers and the XLA command-buffer flags
#             (about 9 minutes; see the stage)
#
# Python and its packages: the machine's own (PYTHON, default python3). WHEELS=DIR installs the
# wheels in DIR first (for instance mujoco and mujoco-mjx 3.17.0 where the machine lacks them),
# --no-deps into a private folder put first on PYTHONPATH; without WHEELS nothing is installed.
# The shaping run reads its demonstrations from .gpu/demos_2hz.npz (made beforehand with
# `python -m mjxwalk.demos --config configs/low_level_shaping.yaml --out .gpu/demos_2hz.npz`), so
# the GPU spends no time recording them. Large outputs (run tars, the compile cache) are split
# into 15 MB parts: cat NAME.tgz.part* | tar xz.
set -u
stage=${1:?usage: device_session.sh train|bench|resume|walk|high|ablation|stress|physics|one [OUT_DIR]}
case $stage in
train | bench | resume | walk | high | ablation | stress | physics | one) ;;
*)
    echo "device_session.sh: error: unknown stage $stage" >&2
    exit 2
    ;;
esac
OUT=${2:-${OUT:-}}
if [ -z "$OUT" ]; then
    echo "device_session.sh: error: give an output folder (second argument, or \$OUT)" >&2
    exit 2
fi
mkdir -p "$OUT" || exit 2
py=${PYTHON:-python3}
site=""
if [ -n "${WHEELS:-}" ]; then
    site=$(mktemp -d)
    "$py" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
        --target "$site" "$WHEELS"/*.whl || exit 1
fi
# The compiled programs come back (jaxcache.tgz.part*, when under CACHE_MB) and may go with the
# next command, which then loads the ones its GPU kind compiled before rather than compiling them
# again (about 90 s each): cat jaxcache.tgz.part* | tar xz -C .gpu, and keep .gpu/jaxcache.
cache=${MJXWALK_JAX_CACHE:-$PWD/.gpu/jaxcache}
mkdir -p "$cache" && du -sh "$cache"
export PYTHONPATH=${site:+$site:}$PWD MJXWALK_JAX_CACHE=$cache PYTHONUNBUFFERED=1
"$py" - <<'EOF2' | tee "$OUT/versions.txt"
import jax, flax, optax, chex, orbax.checkpoint as ocp, mujoco, numpy
print("jax", jax.__version__, "flax", flax.__version__, "optax", optax.__version__,
      "chex", chex.__version__, "orbax", ocp.__version__ if hasattr(ocp, "__version__") else "?",
      "mujoco", mujoco.__version__, "numpy", numpy.__version__, jax.devices())
EOF2
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$OUT/versions.txt"
git rev-parse --short HEAD | tee -a "$OUT/versions.txt"
nvidia-smi --query-gpu=timestamp,utilization.gpu,memory.used --format=csv -l 15 > "$OUT/gpu_use.csv" &
smi=$!

small="--set train.save_replay=false --set train.save_env_state=false"
tar_runs() {  # one tar per run folder; the replay memory and env states were never saved
    for d in runs/gpu-*; do [ -d "$d" ] && tar czf "$OUT/$(basename "$d").tgz" -C runs "$(basename "$d")"; done
}

if [ "$stage" = one ]; then
    timeout -k 20 "${BENCH_S:-230}" "$py" benchmarks/updates_per_second.py --batch-sizes "${BATCHES:-4096}" \
        --baseline-steps 4 --json "$OUT/ups.json" 2>&1 | tee "$OUT/ups.log"
    stage=train TRAIN_S=${TRAIN_S:-260} LOW_UPDATES=${LOW_UPDATES:-1184} KILL_S=${KILL_S:-60}
    HIGH=${HIGH:-0} LOW_ITERS=${LOW_ITERS:-15} LOW_CKPT=${LOW_CKPT:-1}  # high level: on the CPU
fi

case $stage in
train)
    # Three runs share the GPU (each held to 30% of its memory). The two low-level runs are the
    # Figure 14 pair: same config but for shaping, same updates; 16 updates per env step (4,096
    # transitions per iteration, so about one sample per transition). The high level is
    # latency-bound (1,280 physics steps per action), so it gets 2,048 envs and 256 updates per
    # action. A TERM at TRAIN_S makes any run still going save a checkpoint and stop.
    export XLA_PYTHON_CLIENT_MEM_FRACTION=0.3
    T=${TRAIN_S:-420}
    low="$small --set train.updates_per_iteration=16 --set train.iterations_per_chunk=${LOW_ITERS:-25}"
    low="$low --set train.checkpoint_every=${LOW_CKPT:-4}"
    low="$low --set train.total_updates=${LOW_UPDATES:-3200}"
    timeout -k "${KILL_S:-120}" -s TERM "$T" "$py" -m mjxwalk.train --config configs/low_level.yaml \
        --run-dir runs/gpu-low-epsilon $low ${EXTRA:-} > "$OUT/low_epsilon.log" 2>&1 &
    pids="$!"
    timeout -k "${KILL_S:-120}" -s TERM "$T" "$py" -m mjxwalk.train --config configs/low_level_shaping.yaml \
        --run-dir runs/gpu-low-shaping $low --set shaping.demo_file=.gpu/demos_2hz.npz ${EXTRA:-} \
        > "$OUT/low_shaping.log" 2>&1 &
    pids="$pids $!"
    if [ "${HIGH:-1}" = 1 ]; then
        timeout -k "${KILL_S:-120}" -s TERM "$T" "$py" -m mjxwalk.train --config configs/high_level.yaml \
            --run-dir runs/gpu-high $small --set env.num_envs=2048 \
            --set train.updates_per_iteration=256 --set train.iterations_per_chunk=2 \
            --set train.checkpoint_every=2 ${EXTRA:-} > "$OUT/high.log" 2>&1 &
        pids="$pids $!"
    fi
    # shellcheck disable=SC2086
    wait $pids
    tar_runs
    ;;
ablation)
    # The low-level ablation ladder: every row in one process, ROW_S seconds each. Tracing
    # holds the GIL (about 2 s a program after a process's first, on a CPU), XLA's compiles do
    # not. THREADS 3 (the default) readies the first rows early when a command holds a few
    # rows; THREADS 8 overlaps more compiles for all ten.
    # Rows run in the order ROWS names them. Each trained row is kept as a run folder and comes
    # back as ablation-row<index>.tgz: the walk stage goes on with one (WALK_TGZ=ablation-row9.tgz
    # WALK_RUN=row9; on the same machine, WALK_RUN=ablation/row9 alone).
    timeout -k 20 "${ABLATION_S:-540}" "$py" benchmarks/low_level_ablation.py \
        --seconds "${ROW_S:-25}" ${ROWS:+--only "$ROWS"} --threads "${THREADS:-3}" \
        --json "$OUT/low_level_ablation.json" --save-runs runs/ablation \
        2>&1 | tee "$OUT/ablation.log"
    for d in runs/ablation/row*; do
        [ -d "$d" ] && tar czf "$OUT/ablation-$(basename "$d").tgz" -C runs/ablation "$(basename "$d")"
    done
    ;;
stress)
    # Step-generator falls: N random legal sequences of L actions from jittered starts,
    # every variant of the feedback gains on the same sequences, in one batch of N x variants.
    # shellcheck disable=SC2086
    timeout -k 20 "${STRESS_S:-540}" "$py" benchmarks/stepgen_stress.py --sequences "${N:-4096}" \
        --length "${L:-50}" ${VARIANTS:-} --json "$OUT/stepgen_stress.json" 2>&1 | tee "$OUT/stress.log"
    ;;
high)
    # configs/high_level.yaml on the GPU for TRAIN_S s (compile included), then, unless EVAL=0,
    # the 100-goal evaluation with full-length trials (the config's 300 actions) with the
    # safeguard and without. A run folder already there, or one from HIGH_TGZ (the high.tgz
    # this stage wrote), is resumed; TRAIN_S=0 only evaluates it. EVAL_MODES picks the
    # evaluations (default "safe plain"). On an H100, 100 full-length trials take about 2.1 s an
    # action (63 s per 30 actions) after a 73-110 s compile: 300 actions take about 12 minutes,
    # more than a 10-minute command, whenever a trial neither falls nor reaches its goal by then.
    # So train in one command (TRAIN_S=540 EVAL=0) and evaluate one mode per command (TRAIN_S=0
    # EVAL_MODES=safe EVAL_S=560 with HIGH_TGZ): that completes when every trial ends within
    # about 210 actions; EXTRA_EVAL passes more flags to the evaluation.
    if [ -n "${HIGH_TGZ:-}" ]; then
        mkdir -p runs && tar xzf "$HIGH_TGZ" -C runs || exit 1
    fi
    if [ -d runs/gpu-high ]; then
        start="--resume"
    else
        start="--config configs/high_level.yaml $small --set env.num_envs=${HIGH_ENVS:-2048}"
        start="$start --set train.updates_per_iteration=${HIGH_UPI:-256}"
        start="$start --set train.iterations_per_chunk=2 --set train.checkpoint_every=2"
    fi
    if [ "${TRAIN_S:-540}" != 0 ]; then
        # shellcheck disable=SC2086
        timeout -k 60 -s TERM "${TRAIN_S:-540}" "$py" -m mjxwalk.train $start \
            --run-dir runs/gpu-high ${EXTRA:-} > "$OUT/high_train.log" 2>&1
        tar czf "$OUT/high.tgz" -C runs gpu-high
    fi
    if [ "${EVAL:-1}" = 1 ]; then
        for mode in ${EVAL_MODES:-safe plain}; do
            flag="" name=high_level_gpu_eval
            [ "$mode" = safe ] && flag="--safe-mode" name=high_level_gpu_eval_safe
            # shellcheck disable=SC2086
            timeout -k 20 "${EVAL_S:-270}" "$py" -m mjxwalk.evaluate --run-dir runs/gpu-high \
                --episodes 100 --seed 0 $flag ${EXTRA_EVAL:-} --json "$OUT/$name.json" \
                > "$OUT/$name.log" 2>&1
            tail -n 3 "$OUT/$name.log"
        done
    fi
    ;;
walk)
    # The low level that walks: train, then evaluate at 5 m. A run folder already there is
    # resumed: one left by an earlier command on this machine, or one unpacked from WALK_TGZ (a
    # tar this stage or the ablation stage wrote before, joined from its parts). The evaluation compiles in about 90 s on an H100: EVAL_S must allow for it.
    # WALK_RUN names the run folder under runs/ (gpu-walk unless an ablation row goes on).
    run=runs/${WALK_RUN:-gpu-walk}
    if [ -n "${WALK_TGZ:-}" ]; then
        mkdir -p runs && tar xzf "$WALK_TGZ" -C runs || exit 1
    fi
    if [ -d "$run" ]; then
        start="--resume"
    else
        start="--config configs/low_level_walk.yaml"
    fi
    # shellcheck disable=SC2086
    timeout -k 60 -s TERM "${TRAIN_S:-420}" "$py" -m mjxwalk.train $start --run-dir "$run" \
        ${EXTRA:-} > "$OUT/walk_train.log" 2>&1
    # shellcheck disable=SC2086
    timeout -k 20 "${EVAL_S:-150}" "$py" -m mjxwalk.evaluate --run-dir "$run" --episodes 100 \
        --seed 0 --goal-distance "${EVAL_GOAL:-5}" --max-seconds "${EVAL_MAX_S:-30}" \
        ${EVAL_EXTRA:-} --json "$OUT/walk_eval${TAG:-}.json" > "$OUT/walk_eval${TAG:-}.log" 2>&1
    tail -n 3 "$OUT/walk_eval${TAG:-}.log"
    if [ "${EXPORT_ALL:-0}" = 1 ]; then
        # Every kept checkpoint as a parameters-only policy folder (about 1.5 MB each, against
        # 10 MB a checkpoint), so that the CPU can evaluate the curve of goals against minutes.
        # One process for them all: a process each would spend its start and imports again.
        "$py" - "$run" /tmp/curve "$(git rev-parse --short HEAD)" <<'EOF3' > /dev/null || exit 1
import os, sys
from mjxwalk import export
run, out, commit = sys.argv[1:4]
steps = sorted((s for s in os.listdir(f"{run}/checkpoints") if s.isdigit()), key=int)
for step in steps:
    export.main(["--run-dir", run, "--step", step, "--out", f"{out}/step{step}",
                 "--device", "one GPU", "--commit", commit])
EOF3
        tar czf "$OUT/curve.tgz" -C /tmp curve
    fi
    # episodes.jsonl (about 30 MB after 8 minutes at 4,096 envs) stays behind; the rest is
    # written in 15 MB parts: cat walk.tgz.part* | tar xz -C runs
    tar czf /tmp/walk.tgz --exclude=episodes.jsonl -C "$(dirname "$run")" "$(basename "$run")"
    split -b 15M /tmp/walk.tgz "$OUT/walk.tgz.part"
    ;;
resume)
    # The high-level run alone, from its last checkpoint, for RESUME_S more seconds.
    timeout -k 120 -s TERM "${RESUME_S:-400}" "$py" -m mjxwalk.train --resume \
        --run-dir runs/gpu-high > "$OUT/high_resume.log" 2>&1
    tar_runs
    ;;
bench)
    timeout -k 30 "${BENCH_S:-380}" "$py" benchmarks/updates_per_second.py \
        --batch-sizes "${BATCHES:-4096,16384}" --baseline-steps 4 --json "$OUT/ups.json" \
        2>&1 | tee "$OUT/ups.log"
    timeout -k 30 "${SHARD_S:-120}" "$py" benchmarks/studies/sharding_overhead.py --batch 4096 \
        --iterations 5 --repeats 5 --json "$OUT/sharding.json" 2>&1 | tee "$OUT/sharding.log"
    ;;
physics)
    # Every part under its own timeout, so that a slow one cannot eat the others, in the
    # order PARTS gives (a,d,b,c: the baseline and the profile first). Every program of a
    # process compiles first, WORKERS at a time (XLA compiles outside the GIL), then each is
    # timed alone. Rows are written to the JSON as they are measured, so a part cut short keeps
    # what it measured. Sizes and timeouts are env vars, so the stage can be tried on a CPU:
    # PYTHON=python A_BATCHES=2 LEVER_SMALL=2 LEVER_BIG=4 FLAG_BATCHES=2 PROFILE_BATCHES=2
    # STEPS=5 REPEATS=1 STAND_S=0.1 ...
    gpu=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -n 1 \
        | grep -oiE 'h100|h200|a100|l4' | tr '[:upper:]' '[:lower:]')
    gpu=${gpu:-cpu}
    steps=${STEPS:-50} reps=${REPEATS:-3} workers=${WORKERS:-8}
    phys="$py benchmarks/physics.py --steps $steps --repeats $reps --compile-workers $workers"
    # The levers: the solver loop's form, contacts, integrator, cone. Newton 2 / 4 and CG are
    # in RESULTS.md table C already. dt changes no cost per step, so it is stood at the small
    # batch only.
    levers=${LEVERS:-full,feet,full+fixed,full+unroll,full+euler,full+feet4,full+elliptic,full+feet4+fixed}
    small_extra=${SMALL_EXTRA-full+dt10}  # SMALL_EXTRA= (empty): none
    cb_flags=${CB_FLAGS:---xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE --xla_gpu_graph_min_graph_size=1}
    for part in $(echo "${PARTS:-a,d,b,c}" | tr ',' ' '); do
        echo "== part $part $(date +%T)"
        case $part in
        a)  # the baseline by batch, with the MJX humanoid as the reference row
            timeout -k 10 "${A_S:-120}" $phys --variants full \
                --batch-sizes "${A_BATCHES:-1,64,512,2048,4096,32768}" \
                --json "$OUT/physics_$gpu.json" 2>&1 | tee "$OUT/physics_a.log"
            ;;
        b)  # one lever at a time, one process per batch; the standing check (STAND_S simulated
            # seconds, from the compiled rollout: no extra compile) at the small batch only
            timeout -k 10 "${B1_S:-110}" $phys --no-humanoid --variants "$levers${small_extra:+,$small_extra}" \
                --batch-sizes "${LEVER_SMALL:-512}" --steps "${LEVER_STEPS:-30}" \
                --stand-seconds "${STAND_S:-10}" --stand-max-batch "${LEVER_SMALL:-512}" \
                --json "$OUT/physics_levers_small.json" 2>&1 | tee "$OUT/physics_b1.log"
            timeout -k 10 "${B2_S:-100}" $phys --no-humanoid --variants "$levers" \
                --batch-sizes "${LEVER_BIG:-32768}" --steps "${LEVER_STEPS:-30}" \
                --json "$OUT/physics_levers_big.json" 2>&1 | tee "$OUT/physics_b2.log"
            ;;
        c)  # XLA flags apply per process: command buffers with while / conditional support,
            # then command buffers off (what XLA's default command buffers already give)
            XLA_FLAGS="$cb_flags" timeout -k 10 "${C1_S:-55}" $phys --no-humanoid \
                --variants full,full+fixed --batch-sizes "${FLAG_BATCHES:-512,32768}" \
                --json "$OUT/physics_cmdbuf.json" 2>&1 | tee "$OUT/physics_c1.log"
            XLA_FLAGS="--xla_gpu_enable_command_buffer=" timeout -k 10 "${C2_S:-40}" $phys \
                --no-humanoid --variants full --batch-sizes "${FLAG_BATCHES:-512,32768}" \
                --json "$OUT/physics_nocmdbuf.json" 2>&1 | tee "$OUT/physics_c2.log"
            ;;
        d)  # profiles, one process per batch (a failed trace export cannot spoil the next);
            # PROFILE_STEPS steps per repetition keep the traces small
            for b in $(echo "${PROFILE_BATCHES:-64,32768}" | tr ',' ' '); do
                rm -rf "/tmp/prof_b$b"
                timeout -k 10 "${D_S:-40}" $py benchmarks/physics.py --no-humanoid --variants full \
                    --batch-sizes "$b" --steps "${PROFILE_STEPS:-10}" --repeats 2 \
                    --profile "/tmp/prof_b$b" --json "$OUT/physics_profiled_b$b.json" \
                    2>&1 | tee "$OUT/physics_d_b$b.log"
                $py benchmarks/trace_summary.py "/tmp/prof_b$b" --json "$OUT/trace_summary_b$b.json" \
                    2>&1 | tee "$OUT/trace_summary_b$b.log"
                # the traces themselves, those under 15 MB
                mkdir -p "$OUT/profile_b$b"
                find "/tmp/prof_b$b" -type f \( -name '*.trace.json.gz' -o -name '*.xplane.pb' \) \
                    -size -15M -exec cp {} "$OUT/profile_b$b/" \; -exec du -h {} \;
            done
            ;;
        *)
            echo "unknown part $part (a, b, c, d)" >&2
            ;;
        esac
    done
    echo "== done $(date +%T)"
    ;;
*)
    echo "unknown stage $stage" >&2
    ;;
esac
kill $smi 2>/dev/null
tar czf /tmp/jaxcache.tgz -C "$(dirname "$cache")" "$(basename "$cache")"
if [ "$(du -m /tmp/jaxcache.tgz | cut -f1)" -lt "${CACHE_MB:-26}" ]; then
    split -b 15M /tmp/jaxcache.tgz "$OUT/jaxcache.tgz.part"
else
    echo "the compile cache ($(du -h /tmp/jaxcache.tgz | cut -f1)) stays behind"
fi
tail -n 4 "$OUT"/*.log
ls -la "$OUT"
