#!/usr/bin/env bash
# One lease of a GPU, planned: probes, then training runs in priority order, each step
# logged and its record packed for the trip home. Meant to run detached
# (``setsid benchmarks/gpu_session.sh SCRATCH &``) so that it outlives the call that
# starts it; later calls copy SCRATCH/packed/* out. Every step runs even if an earlier
# one failed; SCRATCH/stages.log has each step's start, end, exit status and seconds.
#
#   benchmarks/gpu_session.sh /tmp/gpu            # the planned session (paper preset)
#   SMOKE=1 benchmarks/gpu_session.sh /tmp/gpu    # the same commands at smoke size (CPU)
#   benchmarks/gpu_session.sh --ship /tmp/gpu "$OUT" 540   # a later call: collect
#
# SEEDS (default 10) sets the seeds of every step; GRID_SEEDS, if set, those of the grid
# steps alone.
#
# Steps (STEPS overrides, comma-separated; DEFAULT_STEPS below is what is left):
# pallas-check (tests/test_pallas_kernel.py on this GPU: the Triton-compiled kernel
# against the lax executor, which the CPU checks only in interpret mode); probe
# (the fused chunk's time, the env at 1 env, seeds 5/10); env-tasks (the env step and
# hold_action alone on the Pallas executor per task: paper, wind, randomised); cmdbuf (the chunk with XLA
# command buffers on); default-train (the README's main job, timed); kernels (the update's
# kernel count and time per method, the fused loop sampling before the store too;
# PATCH=FILE[@VARIANTS],... also on this tree with each FILE applied: update and fused
# chunk, or the chunk's VARIANTS alone); a grid configuration by
# its name (td3, sac, dqn, sac-amelpredsto, ...: its record, SEEDS or GRID_SEEDS seeds);
# arms-sto, arms-td3 (the authors' protocol, one field at a time on the paper's: arms of
# one compiled sweep each), arms-sto-b128, arms-td3-b128 (batch 128 alone, and the whole
# authors' protocol), arms-sto-core (six of arms-sto's arms, for a short lease);
# authors-reward-450k (TD3 and TD3-AmelPredSto under --protocol authors:reward); fast
# (TD3 and TD3-AmelPredSto, fast preset); ablation (TD3-AmelPredSto sweep:
# repr_coef x repr_target_sample x repr_min_std); ablation-b128 (repr_coef at batch 128);
# robustness (the fast runs flown under the other presets and at the stress levels);
# variants (trained on each, then flown); variant-bench (env cost, expert SR per
# variant); other-envs (Brax). A file SCRATCH/skip_NAME
# makes the loop pass over step NAME.
#
# The device lacks some dependencies: ``bash benchmarks/device_wheels.sh`` puts their
# wheels in .whl/ (``MUJOCO=1`` or ``BRAX=1`` for the steps that need those), carried and
# installed with ``pip install --no-deps --target``; ``benchmarks/device_rehearsal.sh``
# runs this plan at smoke size on the CPU with that software, before a lease.
set -u
if [ "${1:-}" = --ship ]; then # --ship SCRATCH OUT [WAIT_S]: wait for the session to end
    # (at most WAIT_S seconds), then copy the log and up to 7 packed records not copied yet
    S=$2
    for _ in $(seq 1 $(((${4:-0} + 9) / 10))); do
        grep -q " done$" "$S/stages.log" 2>/dev/null && break
        sleep 10
    done
    cp "$S/stages.log" "$3/" 2>/dev/null
    touch "$S/shipped"
    for f in $(ls -tr "$S/packed" | head -100); do
        grep -qx "$f" "$S/shipped" && continue
        [ "$(ls "$3" | wc -l)" -ge 8 ] && break
        cp "$S/packed/$f" "$3/" && echo "$f" >>"$S/shipped"
    done
    cat "$S/stages.log"
    exit 0
fi
S=${1:-/tmp/gpu}
mkdir -p "$S/json" "$S/logs" "$S/packed" "$S/grid" "$S/runs"
cd "$(dirname "$0")/.."
CLI="python -m jaxogn.cli.main"
if [ -n "${SMOKE:-}" ]; then
    PRESET=smoke SEEDS=2 ITERS=20 PSEEDS=2,3 RUN="--steps 1000 --chunk-steps 500 --eval-chunks 2"
    ABLATION_RUN=""
    FAST_RUN="$RUN"
    MAIN_RUN="--preset smoke $RUN"
else
    # PSEEDS: issue #33's 10 seeds against 5
    PRESET=paper SEEDS=${SEEDS:-10} ITERS=2000 PSEEDS=5,10 RUN="" FAST_RUN="" MAIN_RUN=""
    # 80 runs cost 2.6 ms per iteration on an H100 (4.4x 5 seeds): 90 K steps, not 450 K
    ABLATION_RUN="--steps 90000 --eval-chunks 5,10"
fi
# what is left (2026-12-22, after the second lease of the day, which ran pallas-check,
# probe, default-train, variant-bench and sac): why the randomised task costs ~2x the
# paper task on the Pallas executor (env-tasks: hold_action alone with a traced vehicle,
# against the nominal one), then the grid's missing configurations (GRID_SEEDS=5 keeps
# the checked-in grid's seeds); the DQN family's records came from the CPU, but DQN's
# GPU time is still wanted
DEFAULT_STEPS=env-tasks,sac-amelpredsto,td3-spr,td3-ni,sac-amelpreddet,sac-spr,td3-tc
DEFAULT_STEPS+=,sac-tc,dqn,ablation-b128,robustness,variants,other-envs

log() { echo "$(date +%T) $*" >>"$S/stages.log"; }
step() { # step NAME CMD...: run CMD with its output in logs/NAME.log, timed
    local name=$1 t0 rc
    shift
    log "start $name"
    t0=$(date +%s)
    "$@" >"$S/logs/$name.log" 2>&1
    rc=$?
    log "end $name rc=$rc $(($(date +%s) - t0)) s"
}
pack() { # pack NAME DIR [full]: metrics, config, evaluation records (and eval npz if full)
    # of the runs under DIR, with the logs of step NAME and of its sub-steps NAME.* (the
    # logs alone when the step wrote no run: they say why)
    local name=$1 dir=$2 part="$S/packed/.$1.part" files="" logs
    [ -d "$dir" ] && files=$(cd "$dir" && find . -name metrics.jsonl -o -name config.json \
        -o -name sweep.csv -o -name '*.npz.json')
    [ -d "$dir" ] && [ "${3:-}" = full ] && files="$files $(cd "$dir" && find . -path '*/eval/*.npz')"
    logs=$(cd "$S" && ls "logs/$name.log" "logs/$name".*.log 2>/dev/null)
    tar czf "$part" ${files:+-C "$dir" $files} -C "$S" $logs 2>>"$S/stages.log"
    if [ "$(stat -c %s "$part")" -gt 15000000 ]; then # over the trip's limit: last eval only
        files=$(cd "$dir" && find . -name metrics.jsonl -o -name config.json -o -name '*_0450000.npz')
        tar czf "$part" -C "$dir" $files -C "$S" $logs 2>>"$S/stages.log"
    fi
    mv "$part" "$S/packed/$name.tgz" # whole files only: --ship may copy at any moment
}
arms() { # arms NAME ALGO REPR SWEEP [ARGS...]: a sweep of arms at the ablation length
    local name=$1 algo=$2 repr=$3 sweep=$4
    shift 4
    step "$name" $CLI train --algo "$algo" --repr "$repr" --preset "$PRESET" \
        --seeds "$SEEDS" $RUN $ABLATION_RUN "$@" --out "$S/runs/$name" --no-progress \
        --sweep "$sweep"
    pack "$name" "$S/runs/$name"
}
# The authors' fields that are per-run switches (jaxogn.protocol), one arm each, and all
ARMS="base | success_truncates=1 | authors_reward=1 | authors_success=1"
ARMS+=" | still_consecutive=1 | normalise_obs=0 | authors_init=1"
STO_ARMS=" | repr_target_delayed=1 | repr_separate_samples=1 | repr_critic_grad=0"
ALL="success_truncates=1;authors_reward=1;authors_success=1;still_consecutive=1"
ALL+=";normalise_obs=0;authors_init=1"
STO_ALL=";repr_target_delayed=1;repr_separate_samples=1"
profile() { # profile NAME PARTS: TD3-AmelPredSto's fused chunk (and update), 5 seeds
    python -m benchmarks.train_profile --parts "$2" --methods td3:amelpred-sto \
        --chunk-variants fused --iters "$ITERS" --seeds 5 --out "$S/json/$1.json"
}
ablate() { # ablate NAME SWEEP [ARGS...]: a TD3-AmelPredSto sweep at the ablation length
    local name=$1 sweep=$2
    shift 2
    step "$name" $CLI train --algo td3 --repr amelpred-sto --preset "$PRESET" \
        --seeds "$SEEDS" $RUN $ABLATION_RUN "$@" --out "$S/runs/$name" --no-progress \
        --sweep "$sweep"
    pack "$name" "$S/runs/$name"
}
fly() { # fly NAME RUN TASK: RUN (trained on TASK) evaluated on the other presets it can
    # fly (a paper run on wind, moving-target, randomised; a variant run on paper; an
    # obstacles run, whose observation has the ranger, on none) and at its stress levels,
    # each record RUN/<task or level>.npz.json (benchmarks/variants_table.py reads them)
    local name=$1 run=$2 t
    case $3 in
    paper) set -- wind moving-target randomised ;;
    obstacles) set -- ;;
    *) set -- paper ;;
    esac
    for t in "$@"; do
        step "$name.$t" $CLI eval "$run" --task "$t" --out "$run/$t.npz"
    done
    step "$name.stress" python -m benchmarks.variants_stress "$run"
}
TASKS=paper,wind,moving-target,obstacles,randomised # the --task presets
CMDBUF="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL"
CMDBUF+=" --xla_gpu_graph_min_graph_size=1"
export XLA_FLAGS=""
# the wheels the device lacks: say at once if one is missing (rliable.library imports
# arch and statsmodels, which a bare ``import rliable`` does not)
for m in distrax gymnasium rliable.library xdist; do
    python -c "import $m" 2>/dev/null || log "missing module $m: carry its wheel (see the header)"
done
for s in $(echo "${STEPS:-$DEFAULT_STEPS}" | tr , ' '); do
    if [ -e "$S/skip_$s" ]; then # a later call may drop what no longer fits the lease
        log "skip $s"
        continue
    fi
    case $s in
    pallas-check)
        step pallas-check python -m pytest -q -p no:cacheprovider -n 0 tests/test_pallas_kernel.py
        pack pallas-check "$S/none"
        ;;
    probe)
        step profile_default profile profile_default update,chunk
        step env_probe python -m benchmarks.env_kernel_probe --variants default,pallas \
            --steps 500 --seeds 5 --out "$S/json/env_kernel_probe.json"
        step seeds python -m benchmarks.train_throughput --methods td3:amelpred-sto \
            --seeds "$PSEEDS" --iterations "$ITERS" --out "$S/json/seeds.json"
        tar czf "$S/packed/.probe.part" -C "$S" json logs stages.log
        mv "$S/packed/.probe.part" "$S/packed/probe.tgz"
        ;;
    env-tasks) # the env step and hold_action alone per task, Pallas executor
        step env-tasks python -m benchmarks.env_kernel_probe --variants pallas --steps 500 \
            --seeds 5 --task paper,wind,randomised --out "$S/json/env_tasks.json"
        tar czf "$S/packed/.env-tasks.part" -C "$S" json/env_tasks.json logs/env-tasks.log
        mv "$S/packed/.env-tasks.part" "$S/packed/env-tasks.tgz"
        ;;
    cmdbuf) # XLA command buffers on, against profile_default (probe)
        XLA_FLAGS="$CMDBUF" step profile_cmdbuf profile profile_cmdbuf chunk
        tar czf "$S/packed/.cmdbuf.part" -C "$S" json/profile_cmdbuf.json logs/profile_cmdbuf.log
        mv "$S/packed/.cmdbuf.part" "$S/packed/cmdbuf.tgz"
        ;;
    default-train) # the README's main job, end to end (the step's seconds are its time)
        step default-train $CLI train $MAIN_RUN --out "$S/runs/default-train" --no-progress
        pack default-train "$S/runs/default-train"
        ;;
    ablation)
        ablate ablation "repr_coef=1,0;repr_target_sample=1,0;repr_min_std=1e-5,0.1"
        ;;
    arms-sto) arms arms-sto td3 amelpred-sto "$ARMS$STO_ARMS" ;;
    arms-td3) arms arms-td3 td3 none "$ARMS" ;;
    arms-sto-core) # six arms: those most likely to matter, for a short lease
        arms arms-sto-core td3 amelpred-sto "base | success_truncates=1 | authors_reward=1 \
| authors_success=1 | $ALL$STO_ALL | repr_critic_grad=0"
        ;;
    arms-sto-b128) # batch 128 is a shape: its own program
        arms arms-sto-b128 td3 amelpred-sto "base | $ALL$STO_ALL" --protocol authors:batch_size
        ;;
    arms-td3-b128) arms arms-td3-b128 td3 none "base | $ALL" --protocol authors:batch_size ;;
    authors-reward-450k) # the protocol of an arm that flipped the order, at full length
        for m in amelpred-sto none; do
            step "$s-$m" $CLI train --algo td3 --repr "$m" --preset "$PRESET" \
                --protocol authors:reward --seeds "$SEEDS" $RUN --out "$S/runs/$s-$m" --no-progress
            pack "$s-$m" "$S/runs/$s-$m" full
        done
        ;;
    kernels) # issue #33: the update's and fused chunk's kernels and time on this GPU, on
        # this tree and on it with each prototype of PATCH (git patches) applied
        K="--parts update,chunk --chunk-variants fused --iters $ITERS --seeds 5"
        step kernels-main python -m benchmarks.train_profile $K \
            --methods td3:amelpred-sto,td3:none,sac:none,dqn:none --out "$S/json/kernels-main.json"
        step kernels-early python -m benchmarks.train_profile --parts chunk \
            --chunk-variants fused-early --iters "$ITERS" --seeds 5 \
            --methods td3:amelpred-sto,td3:none --out "$S/json/kernels-early.json"
        for p in $(echo "${PATCH:-}" | tr , ' '); do # FILE[@CHUNK_VARIANTS]
            f=${p%%@*} k=$K n=kernels-patched-$(basename "${p%%@*}" .patch)
            [ "$p" != "$f" ] && k="--parts chunk --chunk-variants ${p#*@} --iters $ITERS --seeds 5"
            rm -rf "$S/tree-patched" && cp -r . "$S/tree-patched"
            (cd "$S/tree-patched" && patch -p1 -s <"$f" &&
                PYTHONPATH="$S/tree-patched:${PYTHONPATH:-}" step "$n" \
                python -m benchmarks.train_profile $k \
                --methods td3:amelpred-sto,td3:none --out "$S/json/$n.json")
        done
        tar czf "$S/packed/.kernels.part" -C "$S" json logs stages.log
        mv "$S/packed/.kernels.part" "$S/packed/kernels.tgz"
        ;;
    ablation-b128) # the authors' scripts' batch (other shapes: a program of its own)
        ablate ablation-b128 "repr_coef=1,0" --batch-size 128
        ;;
    fast)
        for m in td3:none td3:amelpred-sto; do
            step "fast-${m/:/-}" $CLI train --algo "${m%%:*}" --repr "${m##*:}" \
                --preset "$([ -n "${SMOKE:-}" ] && echo smoke || echo fast)" $FAST_RUN \
                --out "$S/runs/fast-${m/:/-}" --no-progress
            pack "fast-${m/:/-}" "$S/runs/fast-${m/:/-}"
        done
        ;;
    robustness) # the fast-preset paper runs (step fast) flown under each variant
        for m in td3-none td3-amelpred-sto; do
            fly "robust-$m" "$S/runs/fast-$m" paper
            pack "robust-$m" "$S/runs/fast-$m"
        done
        ;;
    variants) # TD3-AmelPredSto, then TD3, trained on each variant (fast preset), flown
        for m in td3:amelpred-sto td3:none; do
            for t in wind moving-target obstacles randomised; do
                n="variant-$t-${m/:/-}"
                step "$n" $CLI train --algo "${m%%:*}" --repr "${m##*:}" --task "$t" \
                    --preset "$([ -n "${SMOKE:-}" ] && echo smoke || echo fast)" $FAST_RUN \
                    --out "$S/runs/$n" --no-progress
                fly "$n" "$S/runs/$n" "$t"
                pack "$n" "$S/runs/$n"
            done
        done
        ;;
    variant-bench) # each variant's env cost over the paper task; the expert's SR per variant
        step variant-bench python -m benchmarks.env_throughput --sizes 1,1024,16384 \
            --backend analytic --rollout pallas,jax --steps 50 --repeats 3 \
            --task "$TASKS" --out "$S/json/variant_env.json"
        step expert-variants python -m benchmarks.expert_variants --task "$TASKS" \
            --out "$S/json/expert.json"
        tar czf "$S/packed/.variant-bench.part" -C "$S" json/variant_env.json json/expert.json \
            logs/variant-bench.log logs/expert-variants.log
        mv "$S/packed/.variant-bench.part" "$S/packed/variant-bench.tgz"
        ;;
    other-envs) # needs brax (+ mujoco, mujoco-mjx) wheels on the device
        step other-envs python -m benchmarks.other_envs --out "$S/json/other_envs.json"
        ;;
    *)
        step "$s" $CLI grid --preset "$PRESET" --seeds "${GRID_SEEDS:-$SEEDS}" $RUN --only "$s" \
            --out "$S/grid" --resume --no-report --no-progress
        pack "$s" "$S/grid/$s" full
        ;;
    esac
done
log "done"
