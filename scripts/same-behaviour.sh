#!/usr/bin/env bash
# Checks that a refactoring changed no result: builds BASE (default: HEAD, the last commit)
# and the working tree, runs with each the bundled
# simulation, the pipeline (quick fit and validation) and a small Monte Carlo, and compares
# every output file byte for byte. Lines that report their own run time (wall-clock ms,
# simulations per second) are the only ones left out; the script names them.
#
#   scripts/same-behaviour.sh [BASE_REV]      # exit 0: identical
#
# Issue 10's layout refactoring was checked against d7565ee (before it) up to the commit
# that regenerated the synthetic data set, and against 06c8407 after it.
#
# The base build lives in ${STANCE_BASE_DIR:-/tmp/stance-base} (kept between runs).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
base_rev=${1:-HEAD}
base_dir=${STANCE_BASE_DIR:-/tmp/stance-base}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

if [ ! -d "$base_dir/src" ]; then
  git -C "$root" worktree add --detach "$base_dir" "$base_rev" >/dev/null
else
  git -C "$base_dir" checkout --quiet --detach "$base_rev"
fi
(cd "$base_dir" && cargo build --release --quiet --bin stance)
(cd "$root" && cargo build --release --quiet --bin stance)

run_all() { # binary, project root, output folder
  local bin=$1 dir=$2 out=$3
  mkdir -p "$out"
  (cd "$dir" &&
    "$bin" simulate --out "$out/simulate" >"$out/simulate.log" &&
    "$bin" pipeline --max-evaluations 600 --out "$out/pipeline" >"$out/pipeline.log" 2>&1 &&
    "$bin" montecarlo --n 120 --seed 3 --threads 2 --quiet --fit "$out/pipeline/fit/fit.json" \
      --out "$out/montecarlo" >"$out/montecarlo.log" 2>&1)
}
run_all "$base_dir/target/release/stance" "$base_dir" "$work/base"
run_all "$root/target/release/stance" "$root" "$work/new"

# Timing lines: the integration's wall-clock ms, rates and durations.
timing='(right-hand-side calls, .* ms \(|simulations/s|samples/s|seconds|per_second|elapsed|wall|"time_s"|run time|[0-9.]+ s\b)'
status=0
while IFS= read -r f; do
  rel=${f#"$work/base/"}
  new="$work/new/$rel"
  if [ ! -f "$new" ]; then
    echo "missing in the new run: $rel"; status=1; continue
  fi
  if ! cmp -s "$f" "$new"; then
    # Compare again without the timing lines of text files.
    if grep -Iq . "$f" && diff <(grep -Ev "$timing" "$f" | sed "s#$work/base#OUT#g; s#$base_dir#ROOT#g") \
                              <(grep -Ev "$timing" "$new" | sed "s#$work/new#OUT#g; s#$root#ROOT#g") >/dev/null; then
      echo "same but for timing lines or paths: $rel"
    else
      echo "DIFFERENT: $rel"; status=1
      diff <(sed "s#$work/base#OUT#g; s#$base_dir#ROOT#g" "$f") <(sed "s#$work/new#OUT#g; s#$root#ROOT#g" "$new") | head -10 || true
    fi
  fi
done < <(find "$work/base" -type f ! -name '*.log' | sort)
n=$(find "$work/base" -type f ! -name '*.log' | wc -l)
if [ "$status" = 0 ]; then echo "same behaviour: $n files compared against $base_rev"; fi
exit "$status"
