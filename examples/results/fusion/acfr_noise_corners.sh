#!/bin/bash
# $1 = ids (known|unknown), $2 = output file, rest: variant args
ids=$1; out=$2; shift 2
cd "$(dirname "$0")/../../.."
: > $out
settings=("0.35 2.5 0.125 1.25")
for sv in 0.2 0.5; do for ss in 1 4; do for sr in 0.05 0.2; do for sb in 0.5 2; do settings+=("$sv $ss $sr $sb"); done; done; done; done
run() { PYTHONPATH=. OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python examples/results/fusion/acfr_noise_corners.py $ids $1 $2 $3 $4 5 "${@:5}" 2>&1 | grep -v Warn; }
i=0
for st in "${settings[@]}"; do
  if (( i % 2 == 0 )); then run $st "$@" >> $out.a & else run $st "$@" >> $out.b; wait; fi
  i=$((i+1))
done
wait
cat $out.a $out.b > $out; rm -f $out.a $out.b
