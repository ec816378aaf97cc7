# The adversary who knows the method (issue 25, docs/adversary.md), on the default bunny.
# Every built-in method at the Geometric league's strength (d_MRMS = 0.02 % of the diagonal, as
# configs/leaderboard.yaml), 2 keys; the attackers who know the method (rewatermark, collusion,
# estimate_remove), the re-extraction attack sdf_remesh, and five families at equal damage
# (each attack's strength calibrated to d_MRMS = 0.02 % and 0.05 % of the watermarked mesh).
#   meshmark run configs/adversary-quick.yaml --jobs 1
name: adversary-quick
output: results/adversary-quick
seed: 25
trials: 1
jobs: 1
models: [pymeshlab:bunny]
methods:
  - name: average_normal
    label: average_normal
    params: {n_bits: 64, capacity: 0.05, exclusion_rings: 2}
    calibrate: &geometric {metric: mrms, target: 0.0002}
  - {name: cho2007_mean, label: cho-mean, params: &bits {n_bits: 64}, calibrate: *geometric}
  - {name: cho2007_variance, label: cho-variance, params: *bits, calibrate: *geometric}
  - {name: ohbuchi2002_spectral, label: ohbuchi, params: *bits, calibrate: *geometric}
  - {name: wang2011_moments, label: wang2011, params: *bits, calibrate: *geometric}
keys: 2
attacks:
  - name: none
  - name: rewatermark
  - name: collusion
    levels: {k: [2, 4, 8], combine: [mean, median]}
  - name: estimate_remove
  - name: sdf_remesh
    levels: {resolution: [64, 128]}
  # equal damage: each attack's one float strength searched to the target d_MRMS (of the watermarked mesh)
  - name: noise_uniform
    calibrate: {metric: mrms, target: [0.0002, 0.0005]}
  - name: smooth_laplacian
    levels: {iterations: 10}
    calibrate: {metric: mrms, target: [0.0002, 0.0005], param: lambda_}
  - name: simplify
    levels: {edges_removed: 0.5}
    calibrate: {metric: mrms, target: [0.0002, 0.0005], param: edges_removed}
  - name: rewatermark
    calibrate: {metric: mrms, target: [0.0002, 0.0005], param: gain}
  - name: estimate_remove
    calibrate: {metric: mrms, target: [0.0002, 0.0005], param: gain}
metrics: [mrms, hausdorff]
attack_metrics: [mrms]
