# The adversary who knows the method (issue 25, docs/adversary.md): every built-in method under both
# leagues of configs/leaderboard.yaml (Geometric: d_MRMS = 0.02 % of the diagonal; Perceptual:
# MSDM2 = 0.15), on the benchmark's Bunny and Venus, 3 keys, 64-bit payloads.
# Attackers who know the method: rewatermark (the owner's method, the attacker's key), collusion of
# k = 2, 4, 8 buyers (mean and median), estimate_remove; the re-extraction attack sdf_remesh at three
# resolutions; and six families at equal damage: each attack's one float strength calibrated to
# d_MRMS = 0.02 %, 0.05 % and 0.1 % of the watermarked mesh.
# Several hours on 2 cores (the quick version, configs/adversary-quick.yaml, takes ~25 minutes):
#   meshmark run configs/adversary.yaml && meshmark leaderboard results/adversary --out results/adversary/board
name: adversary
output: results/adversary
seed: 25
trials: 1
jobs: 2
models:
  - ../../shared/models/bunny_holefilled_34835v_69666f_pmpdata.off
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
methods:
  - name: average_normal
    label: average_normal-geometric
    params: &faithful {n_bits: 64, capacity: 0.05, exclusion_rings: 2}
    calibrate: &geometric {metric: mrms, target: 0.0002}
  - name: average_normal
    label: average_normal-perceptual
    params: *faithful
    calibrate: &perceptual {metric: msdm2, target: 0.15}
  - {name: cho2007_mean, label: cho-mean-geometric, params: &bits {n_bits: 64}, calibrate: *geometric}
  - {name: cho2007_mean, label: cho-mean-perceptual, params: *bits, calibrate: *perceptual}
  - {name: cho2007_variance, label: cho-variance-geometric, params: *bits, calibrate: *geometric}
  - {name: cho2007_variance, label: cho-variance-perceptual, params: *bits, calibrate: *perceptual}
  - {name: ohbuchi2002_spectral, label: ohbuchi-geometric, params: *bits, calibrate: *geometric}
  - {name: ohbuchi2002_spectral, label: ohbuchi-perceptual, params: *bits, calibrate: *perceptual}
  - {name: wang2011_moments, label: wang2011-geometric, params: *bits, calibrate: *geometric}
  - {name: wang2011_moments, label: wang2011-perceptual, params: *bits, calibrate: *perceptual}
keys: 3
attacks:
  - name: none
  - name: rewatermark
  - name: collusion
    levels: {k: [2, 4, 8], combine: [mean, median]}
  - name: estimate_remove
  - name: sdf_remesh
    levels: {resolution: [64, 128, 256]}
  # equal damage: each attack's one float strength searched to the target d_MRMS (of the watermarked mesh)
  - name: noise_uniform
    calibrate: {metric: mrms, target: &damage [0.0002, 0.0005, 0.001]}
  - name: smooth_laplacian
    levels: {iterations: 10}
    calibrate: {metric: mrms, target: *damage, param: lambda_}
  - name: simplify
    levels: {edges_removed: 0.5}
    calibrate: {metric: mrms, target: *damage, param: edges_removed}
  - name: remesh
    calibrate: {metric: mrms, target: *damage, param: target_edge}
  # a second mark's and the histogram inverse's damage saturate on Cho variance (about 0.08 %), and a
  # Wang 2011 re-embedding's jumps: such a cell is scored at the most damage up to its target (ceiling)
  - name: rewatermark
    calibrate: {metric: mrms, target: *damage, param: gain, ceiling: true}
  - name: estimate_remove
    calibrate: {metric: mrms, target: *damage, param: gain, ceiling: true}
metrics: [mrms, hausdorff, msdm2]
attack_metrics: [mrms]
