#!/usr/bin/env bash
# 200x200 linear assignment: ours (criterion) and scipy.optimize.linear_sum_assignment on the
# same matrix, in one run. Installs scipy for the comparison if missing.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -c "import scipy" 2>/dev/null || python3 -m pip install -q scipy
cargo bench -p mapping --bench assignment -- --warm-up-time 1 --measurement-time 3
python3 - <<'PY'
import time, timeit, numpy as np
from scipy.optimize import linear_sum_assignment
for n in (50, 200):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    m = ((i * 7919 + j * 104729 + (i * j) % 97) % 1000).astype(float)
    reps = 200
    times = sorted(t / reps for t in timeit.repeat(lambda: linear_sum_assignment(m), number=reps, repeat=11))
    cpu = sorted(t / reps for t in timeit.repeat(lambda: linear_sum_assignment(m), number=reps, repeat=11, timer=time.thread_time))
    print(f"scipy linear_sum_assignment {n}x{n} (thread CPU time): median {cpu[5]*1e6:.1f} us, min {cpu[0]*1e6:.1f} us")
    r, c = linear_sum_assignment(m)
    print(f"scipy linear_sum_assignment {n}x{n}: median {times[5]*1e6:.1f} us, min {times[0]*1e6:.1f} us  (optimum total {m[r, c].sum():.0f})")
PY
