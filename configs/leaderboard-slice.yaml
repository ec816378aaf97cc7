# One slice of the leaderboard sweep for measuring speed (issue 27): the benchmark's Bunny, one key,
# the twelve one-target settings of configs/leaderboard.yaml (every method at the Geometric d_MRMS 0.02 %
# and the Perceptual MSDM2 0.15), the same attack levels, with the attack distortion measured (as the
# leaderboard run of issue 17 did): 12 embeddings, 276 cells.
#   python benchmarks/bench_sweep.py configs/leaderboard-slice.yaml --jobs 1 --compare REV
name: leaderboard-slice
output: results/leaderboard-slice
seed: 2010
trials: 1
jobs: 1
models:
  - ../../shared/models/bunny_holefilled_34835v_69666f_pmpdata.off
methods:
  - {name: average_normal, label: faithful-geometric,
     params: &faithful {n_bits: 64, capacity: 0.05, exclusion_rings: 2}, calibrate: &geometric {metric: mrms, target: 0.0002}}
  - {name: average_normal, label: faithful-perceptual, params: *faithful, calibrate: &perceptual {metric: msdm2, target: 0.15}}
  - {name: average_normal, label: beat-geometric, calibrate: *geometric,
     params: &beat {n_bits: 64, capacity: 0.05, exclusion_rings: 2, shape: bump, bump_rings: 2, spread: 8,
                    frame_fit: procrustes_all, align: icp_refine}}
  - {name: average_normal, label: beat-perceptual, params: *beat, calibrate: *perceptual}
  - {name: cho2007_mean, label: cho-mean-geometric, params: &bits {n_bits: 64}, calibrate: *geometric}
  - {name: cho2007_mean, label: cho-mean-perceptual, params: *bits, calibrate: *perceptual}
  - {name: cho2007_variance, label: cho-variance-geometric, params: *bits, calibrate: *geometric}
  - {name: cho2007_variance, label: cho-variance-perceptual, params: *bits, calibrate: *perceptual}
  - {name: ohbuchi2002_spectral, label: ohbuchi-geometric, params: *bits, calibrate: *geometric}
  - {name: ohbuchi2002_spectral, label: ohbuchi-perceptual, params: *bits, calibrate: *perceptual}
  - {name: wang2011_moments, label: wang2011-geometric, params: *bits, calibrate: *geometric}
  - {name: wang2011_moments, label: wang2011-perceptual, params: *bits, calibrate: *perceptual}
keys: 1
attacks:
  - name: similarity
  - name: reorder
  - name: noise_uniform
    levels: {amplitude: [0.0005, 0.001, 0.003, 0.005]}
  - name: smooth_laplacian
    levels: {lambda_: 0.1, iterations: [5, 10, 30, 50]}
  - name: quantize
    levels: {bits: [11, 10, 9, 8, 7]}
  - name: subdivide_midpoint
  - name: subdivide_sqrt3
  - name: subdivide_loop
  - name: simplify
    levels: {edges_removed: [0.1, 0.3, 0.5, 0.7, 0.9]}
metrics: [mrms, hausdorff, msdm2]
attack_metrics: [mrms]
