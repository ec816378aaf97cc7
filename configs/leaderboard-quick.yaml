# A small leaderboard (issue 24) to check the page in minutes: the built-in bunny, 2 keys, 2 trials
# of the random attacks, three 64-bit methods (two blind, one non-blind) each calibrated to two
# d_MRMS targets (0.01 % and 0.02 % of the diagonal: one league, two targets, a trade-off curve per
# method), a few geometry attacks.
#   meshmark run configs/leaderboard-quick.yaml --jobs 1
#   meshmark leaderboard results/leaderboard-quick --out results/leaderboard-quick/board
name: leaderboard-quick
output: results/leaderboard-quick
seed: 2010
trials: 2
jobs: 1
models: [pymeshlab:bunny]
methods:
  - {name: cho2007_mean, label: cho-mean@0.01, params: &bits {n_bits: 64}, calibrate: &t1 {metric: mrms, target: 0.0001}}
  - {name: cho2007_mean, label: cho-mean@0.02, params: *bits, calibrate: &t2 {metric: mrms, target: 0.0002}}
  - {name: cho2007_variance, label: cho-variance@0.01, params: *bits, calibrate: *t1}
  - {name: cho2007_variance, label: cho-variance@0.02, params: *bits, calibrate: *t2}
  - {name: ohbuchi2002_spectral, label: ohbuchi@0.01, params: *bits, calibrate: *t1}
  - {name: ohbuchi2002_spectral, label: ohbuchi@0.02, params: *bits, calibrate: *t2}
keys: 2
attacks:
  - name: noise_uniform
    levels: {amplitude: [0.001, 0.003]}
  - name: smooth_laplacian
    levels: {lambda_: 0.1, iterations: [5, 10]}
  - name: quantize
    levels: {bits: [9, 8]}
  - name: subdivide_midpoint
  - name: simplify
    levels: {edges_removed: [0.3, 0.7]}
metrics: [mrms, msdm2]
attack_metrics: [mrms]
# Null hypotheses (issue 35): per cell one unwatermarked original and two wrong keys: 132 H1 + 132 + 264 null
# rows; 66 null rows per setting (22 cells) resolve neither FPR 1 % nor 0.1 % (the page says so).
null_runs: {unwatermarked: true, wrong_keys: 2}
plots: false
