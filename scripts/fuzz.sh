#!/usr/bin/env bash
# Runs every cargo-fuzz target in fuzz/ for SECONDS each (default 60) and prints the number
# of executions per target and any crash found. Installs the nightly toolchain and cargo-fuzz
# when missing. Corpora grow in fuzz/corpus/TARGET (seeded from fuzz/seeds/TARGET and the
# shared models in ../shared/models); crashes land in fuzz/artifacts/TARGET.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]
#
# Each run is limited to 2 GiB of RSS (-rss_limit_mb) and 1 s per input (-timeout), the
# budgets of issue 10; an input over either counts as a finding.
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_PER_TARGET=${1:-60}
shift || true
if ! rustup toolchain list | grep -q '^nightly'; then
    rustup toolchain install nightly --profile minimal
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi
TARGETS=("$@")
if [ ${#TARGETS[@]} -eq 0 ]; then
    mapfile -t TARGETS < <(cd fuzz && cargo +nightly fuzz list)
fi
SHARED=../shared/models
seed() {
    local t=$1 dir=fuzz/corpus/$1
    mkdir -p "$dir" "fuzz/artifacts/$t"
    cp -n fuzz/seeds/"$t"/* "$dir"/ 2>/dev/null || true
    local exts
    case $t in
        obj) exts="obj" ;; ply) exts="ply" ;; stl) exts="stl" ;; off) exts="off" ;;
        gltf) exts="gltf glb" ;; otx) exts="otx" ;; *) exts="" ;;
    esac
    for e in $exts; do
        find "$SHARED" -maxdepth 2 -type f -name "*.$e" -size -4M -exec cp -n {} "$dir"/ \; 2>/dev/null || true
    done
}
(cd fuzz && cargo +nightly fuzz build -O)
summary=()
status=0
for t in "${TARGETS[@]}"; do
    seed "$t"
    log=fuzz/artifacts/$t/last-run.log
    set +e
    (cd fuzz && cargo +nightly fuzz run -O "$t" -- -max_total_time="$SECONDS_PER_TARGET" \
        -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=1 -max_len=1048576 -print_final_stats=1 \
        ) >"$log" 2>&1
    rc=$?
    set -e
    execs=$(grep -E '^stat::number_of_executed_units' "$log" | awk '{print $2}' | tail -1)
    crashes=$(find "fuzz/artifacts/$t" -type f ! -name '*.log' | wc -l)
    line="$t: ${execs:-?} executions in ${SECONDS_PER_TARGET}s, exit $rc, $crashes artifact(s)"
    echo "$line"
    summary+=("$line")
    if [ $rc -ne 0 ]; then
        status=1
        grep -E 'ERROR|panicked|Test unit written' "$log" | head -5 || true
    fi
done
echo "--- summary"
printf '%s\n' "${summary[@]}"
exit $status
