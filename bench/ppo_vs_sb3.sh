#!/usr/bin/env bash
# PPO throughput, metaprl vs Stable-Baselines3, at the paper's settings (SPEC §3.1), one thread each.
#
#   bash bench/ppo_vs_sb3.sh                     # STEPS=50000 REPEATS=3
#   STEPS=20000 REPEATS=1 bash bench/ppo_vs_sb3.sh
#
# Env vars: STEPS (50000), REPEATS (3, median per side), VENV (/tmp/metaprl-sb3-venv),
# ENVS ("cartpole hanoi4"), METAPRL_BIN (use this binary, skip the cargo build),
# PROGRAMS ("program-linear:hanoi4 program-gru:hanoi4 program-gru:hiking4": metaprl's program
# policies, which SB3 has no counterpart for; "" skips them). Logs of every run go to $LOGDIR
# (a fresh temp dir by default).
set -uo pipefail

STEPS=${STEPS:-50000}
REPEATS=${REPEATS:-3}
VENV=${VENV:-/tmp/metaprl-sb3-venv}
ENVS=${ENVS:-"cartpole hanoi4"}
PROGRAMS=${PROGRAMS-"program-linear:hanoi4 program-gru:hanoi4 program-gru:hiking4"}
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
LOGDIR=${LOGDIR:-$(mktemp -d /tmp/ppo_vs_sb3.XXXXXX)}
mkdir -p "$LOGDIR"

# One thread for both sides.
export RAYON_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1

say() { echo "== $*" >&2; }

# ---- (a) the SB3 venv ------------------------------------------------------------------------
PY="$VENV/bin/python"
SB3_OK=1
if ! "$PY" -c 'import stable_baselines3, gymnasium, torch' 2>/dev/null; then
    say "creating venv $VENV and installing stable-baselines3 + gymnasium (PyPI torch: ~3 GB of wheels, ~5 GB on disk)"
    t0=$SECONDS
    if python3 -m venv "$VENV" \
        && "$PY" -m pip install -q --upgrade pip \
        && "$PY" -m pip install -q stable-baselines3 gymnasium; then
        say "installed in $((SECONDS - t0)) s ($(du -sh "$VENV" | cut -f1) on disk)"
    else
        say "SB3 install failed: the SB3 side will be skipped"
        SB3_OK=0
    fi
fi
# The SB3 side trains on metaprl's own Hanoi (metaprl/Hanoi-v0), so both sides step the same Rust
# environment: (re)install the Python package from this checkout (an incremental maturin build).
if [ "$SB3_OK" = 1 ] && ! "$PY" -m pip install -q "$ROOT/python" >"$LOGDIR/pip-metaprl.log" 2>&1; then
    say "pip install ./python failed (see $LOGDIR/pip-metaprl.log): the SB3 side will be skipped"
    SB3_OK=0
fi
if [ "$SB3_OK" = 1 ]; then
    say "sb3 side: $("$PY" -c 'import stable_baselines3 as s, torch, gymnasium as g; print(f"stable-baselines3 {s.__version__}, torch {torch.__version__}, gymnasium {g.__version__}")')"
fi

# ---- (b) metaprl -----------------------------------------------------------------------------
BIN=${METAPRL_BIN:-"${CARGO_TARGET_DIR:-$ROOT/target}/release/metaprl"}
MP_OK=1
if [ -n "${METAPRL_BIN:-}" ]; then
    say "using METAPRL_BIN=$BIN (no build)"
elif say "cargo build --release" && ! (cd "$ROOT" && cargo build --release 2>"$LOGDIR/cargo-build.log"); then
    say "cargo build --release failed (see $LOGDIR/cargo-build.log): the metaprl side will be skipped"
    MP_OK=0
fi

# ---- helpers ---------------------------------------------------------------------------------
# Last line's "steps/s: <float>", or nothing.
steps_per_s() { tail -n 1 "$1" | sed -n 's/.*steps\/s: *\([0-9.eE+-]*\).*/\1/p'; }
median() {
    printf '%s\n' "$@" | sed '/^$/d' | sort -g | awk '{a[NR]=$1}
        END { if (NR == 0) print "n/a"; else if (NR % 2) print a[(NR + 1) / 2];
              else printf "%.1f\n", (a[NR / 2] + a[NR / 2 + 1]) / 2 }'
}
metaprl_env() {
    case "$1" in
        cartpole) echo cartpole ;;
        hanoi*) echo "hanoi:${1#hanoi}" ;;
        hiking*) echo "hiking:${1#hiking}" ;;
        *) echo "$1" ;;
    esac
}

MP_MISSING_SAID=0
declare -A MP_MED SB3_MED

# ---- (c) the runs ----------------------------------------------------------------------------
for env in $ENVS; do
    mp_vals=() sb3_vals=()
    for ((r = 1; r <= REPEATS; r++)); do
        if [ "$MP_OK" = 1 ]; then
            log="$LOGDIR/metaprl-$env-$r.log"
            "$BIN" bench ppo --env "$(metaprl_env "$env")" --steps "$STEPS" >"$log" 2>&1
            rc=$?
            v=$(steps_per_s "$log")
            if [ "$rc" = 0 ] && [ -n "$v" ]; then
                mp_vals+=("$v")
                say "metaprl $env run $r/$REPEATS: $(tail -n 1 "$log")"
            elif [ "$MP_MISSING_SAID" = 0 ]; then
                say "metaprl bench ppo not available (exit $rc; $(grep -m1 -i 'error' "$log" || head -n 1 "$log")); see $log"
                MP_MISSING_SAID=1
            fi
        fi
        if [ "$SB3_OK" = 1 ]; then
            log="$LOGDIR/sb3-$env-$r.log"
            "$PY" "$ROOT/bench/sb3_ppo.py" --env "$env" --steps "$STEPS" >"$log" 2>&1
            rc=$?
            v=$(steps_per_s "$log")
            if [ "$rc" = 0 ] && [ -n "$v" ]; then
                sb3_vals+=("$v")
                say "sb3 $env run $r/$REPEATS: $(grep 'rollout s:' "$log" | sed 's/^sb3 [^ ]* //')  |  $(tail -n 1 "$log")"
            else
                say "sb3 $env run $r failed (exit $rc); see $log"
            fi
        fi
    done
    MP_MED[$env]=$(median "${mp_vals[@]+"${mp_vals[@]}"}")
    SB3_MED[$env]=$(median "${sb3_vals[@]+"${sb3_vals[@]}"}")
done

# ---- table -----------------------------------------------------------------------------------
echo
echo "PPO throughput, steps/s (median of $REPEATS, $STEPS steps, 1 thread; logs in $LOGDIR)"
printf '%-10s %16s %14s %10s\n' env "metaprl steps/s" "sb3 steps/s" ratio
for env in $ENVS; do
    m=${MP_MED[$env]} s=${SB3_MED[$env]}
    if [ "$m" != n/a ] && [ "$s" != n/a ]; then
        ratio=$(awk -v a="$m" -v b="$s" 'BEGIN { printf "%.2fx", a / b }')
    else
        ratio=n/a
    fi
    printf '%-10s %16s %14s %10s\n' "$env" "$m" "$s" "$ratio"
done
if [ "$MP_MISSING_SAID" = 1 ] || [ "$MP_OK" = 0 ]; then
    echo "(metaprl bench ppo not available: only the SB3 figures are real)"
fi

# ---- program policies (metaprl only) ----------------------------------------------------------
# The search graph of depth 6 with the bilevel pair of updates per buffer; GRU cells at the
# GRU programs' preset (buffer 500; on Hanoi SPEC's 16 chunks, 2 a minibatch; on Stacking and
# Hiking one-step chunks, 63 a minibatch). Beside them the MLP's figure on the same
# environment, where it was measured above.
if [ "$MP_OK" = 1 ] && [ -n "$PROGRAMS" ]; then
    echo
    echo "metaprl program policies, steps/s (median of $REPEATS, $STEPS steps, 1 thread; SB3 has no counterpart)"
    printf '%-16s %-10s %16s %18s %14s\n' policy env "metaprl steps/s" "us per minibatch" "MLP steps/s"
    for item in $PROGRAMS; do
        policy=${item%%:*} env=${item#*:}
        vals=() mbs=()
        for ((r = 1; r <= REPEATS; r++)); do
            log="$LOGDIR/metaprl-$policy-$env-$r.log"
            "$BIN" bench ppo --env "$(metaprl_env "$env")" --policy "$policy" --steps "$STEPS" >"$log" 2>&1
            v=$(steps_per_s "$log")
            mb=$(sed -n 's/.*update .*(\([0-9.]*\) us\/minibatch.*/\1/p' "$log" | head -n 1)
            if [ -n "$v" ]; then
                vals+=("$v") mbs+=("$mb")
                say "metaprl $policy $env run $r/$REPEATS: $(tail -n 1 "$log")"
            else
                say "metaprl $policy $env run $r failed; see $log"
            fi
        done
        printf '%-16s %-10s %16s %18s %14s\n' "$policy" "$env" "$(median "${vals[@]+"${vals[@]}"}")" \
            "$(median "${mbs[@]+"${mbs[@]}"}")" "${MP_MED[$env]:-n/a}"
    done
fi
