#!/usr/bin/env bash
# Fuzzes the decoders that a device, a network peer or a file can reach (libFuzzer through
# cargo-fuzz; optional and heavy, not part of scripts/test).
#
#   scripts/fuzz.sh                  # every target, 10 million inputs each
#   scripts/fuzz.sh jpeg 1000000     # one target, a million inputs
#   FUZZ_MERGE=1 scripts/fuzz.sh     # afterwards, add inputs with new edge coverage to the kept corpus
#
# Targets (bodies in crates/unibidex-fuzz/src/lib.rs): webxr_frame webxr_control xarm dynamixel
# urdf config replay pedal mcap jpeg. Each run starts from the kept corpus fuzz/corpus/<target>/
# (read-only) and a scratch corpus fuzz/corpus-work/<target>/; a crash, a hang (an input over
# FUZZ_TIMEOUT s, default 10) or an allocation over FUZZ_MALLOC_MB (default 512 MB) stops the
# target and leaves its input in fuzz/artifacts/<target>/. Prints, per target, the inputs run,
# exec/s and libFuzzer's coverage figures (cov: edges, ft: features).
#
# Needs `cargo install cargo-fuzz`; a stable toolchain works with RUSTC_BOOTSTRAP=1 (set here).
# FUZZ_SANITIZER=address builds with AddressSanitizer (slower; the decoders are safe Rust, so
# the default is none: panics, overflows — debug assertions are on —, hangs and huge allocations
# are what is looked for). Runs under `nice -n 19`.
set -euo pipefail
cd "$(dirname "$0")/.."

ALL=(webxr_frame webxr_control xarm dynamixel urdf config replay pedal mcap jpeg)
target="${1:-all}"
runs="${2:-10000000}"
timeout="${FUZZ_TIMEOUT:-10}"
malloc_mb="${FUZZ_MALLOC_MB:-512}"
sanitizer="${FUZZ_SANITIZER:-none}"

if [[ "$target" == all ]]; then
    targets=("${ALL[@]}")
else
    targets=("$target")
fi

command -v cargo-fuzz >/dev/null || {
    echo "cargo-fuzz is not installed: cargo install cargo-fuzz" >&2
    exit 2
}

export RUSTC_BOOTSTRAP=1
mkdir -p fuzz/artifacts
nice -n 19 cargo fuzz build -O -a -s "$sanitizer" >/dev/null 2>fuzz/artifacts/build.log \
    || { cat fuzz/artifacts/build.log >&2; exit 1; }
bin_dir="fuzz/target/$(rustc -vV | sed -n 's/^host: //p')/release"

summary=()
failed=0
for t in "${targets[@]}"; do
    mkdir -p "fuzz/corpus-work/$t" "fuzz/artifacts/$t"
    log="fuzz/artifacts/$t/run.log"
    # The raw logs are large inputs; longer mutations than this only slow the run down.
    max_len=()
    [[ "$t" == mcap ]] && max_len=(-max_len="${FUZZ_MCAP_MAX_LEN:-16384}")
    start=$(date +%s)
    set +e
    nice -n 19 "$bin_dir/$t" \
        -runs="$runs" -timeout="$timeout" -malloc_limit_mb="$malloc_mb" -rss_limit_mb=2048 \
        -print_final_stats=1 -artifact_prefix="fuzz/artifacts/$t/" "${max_len[@]}" \
        "fuzz/corpus-work/$t" "fuzz/corpus/$t" >"$log" 2>&1
    rc=$?
    set -e
    secs=$(( $(date +%s) - start ))
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    eps=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
    last=$(grep -E '^#[0-9]+.*cov: ' "$log" | tail -1 || true)
    cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
    ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
    corp=$(sed -n 's/.* corp: \([^ ]*\).*/\1/p' <<<"$last")
    status=ok
    if [[ $rc -ne 0 ]]; then
        status="FAILED (exit $rc; see $log and fuzz/artifacts/$t/)"
        failed=1
    fi
    line=$(printf '%-14s inputs %11s  exec/s %7s  cov %6s  ft %6s  corpus %-12s %6ss  %s' \
        "$t" "${execs:-?}" "${eps:-?}" "${cov:-?}" "${ft:-?}" "${corp:-?}" "$secs" "$status")
    echo "$line"
    summary+=("$line")
    if [[ "${FUZZ_MERGE:-0}" == 1 && $rc -eq 0 ]]; then
        # Only inputs that add edge coverage (set cover, without hit counters), so that the
        # kept corpus stays small.
        nice -n 19 "$bin_dir/$t" -set_cover_merge=1 -use_counters=0 -timeout="$timeout" \
            -malloc_limit_mb="$malloc_mb" "${max_len[@]}" \
            "fuzz/corpus/$t" "fuzz/corpus-work/$t" >"fuzz/artifacts/$t/merge.log" 2>&1
    fi
done

echo
echo "fuzzing summary ($(date -u +%Y-%m-%dT%H:%MZ), $runs inputs asked per target, sanitizer $sanitizer)"
printf '%s\n' "${summary[@]}"
exit $failed
