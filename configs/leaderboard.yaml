# The leaderboard sweep (issue 17, docs/leaderboard.md): every built-in method of `meshmark methods`
# under both protocols of Wang et al. 2010 (../shared/docs/wang2010-protocol.md), on its Bunny and Venus.
#   Geometric  - strength calibrated to d_MRMS = 0.02 % of the diagonal (mrms target 0.0002);
#   Perceptual - strength calibrated to MSDM2 = 0.15.
# Each calibration target is one league of the leaderboard. 64-bit payload, 5 keys (= trials with
# random payloads and keys), the benchmark's attack levels (as configs/wang2010.yaml).
# Methods: the seed paper's average_normal as written (faithful, configs/paper-beat.yaml) and the
# setting that beats it (beat, same file; alpha is calibrated here), Cho 2007 mean and variance,
# Ohbuchi 2002 spectral, Wang 2011 moments (defaults of `meshmark methods`, alpha calibrated).
# About an hour on 2 cores:
#   meshmark run configs/leaderboard.yaml && meshmark leaderboard results/leaderboard --out results/leaderboard/board
name: leaderboard
output: results/leaderboard
seed: 2010
trials: 1
jobs: 2
models:
  - ../../shared/models/bunny_holefilled_34835v_69666f_pmpdata.off
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
methods:
  - name: average_normal
    label: faithful-geometric
    params: &faithful {n_bits: 64, capacity: 0.05, exclusion_rings: 2}
    calibrate: &geometric {metric: mrms, target: 0.0002}
  - name: average_normal
    label: faithful-perceptual
    params: *faithful
    calibrate: &perceptual {metric: msdm2, target: 0.15}
  - name: average_normal
    label: beat-geometric
    params: &beat {n_bits: 64, capacity: 0.05, exclusion_rings: 2, shape: bump, bump_rings: 2, spread: 8,
                   frame_fit: procrustes_all, align: icp_refine}
    calibrate: *geometric
  - name: average_normal
    label: beat-perceptual
    params: *beat
    calibrate: *perceptual
  - name: cho2007_mean
    label: cho-mean-geometric
    params: &bits {n_bits: 64}
    calibrate: *geometric
  - name: cho2007_mean
    label: cho-mean-perceptual
    params: *bits
    calibrate: *perceptual
  - name: cho2007_variance
    label: cho-variance-geometric
    params: *bits
    calibrate: *geometric
  - name: cho2007_variance
    label: cho-variance-perceptual
    params: *bits
    calibrate: *perceptual
  - name: ohbuchi2002_spectral
    label: ohbuchi-geometric
    params: *bits
    calibrate: *geometric
  - name: ohbuchi2002_spectral
    label: ohbuchi-perceptual
    params: *bits
    calibrate: *perceptual
  - name: wang2011_moments
    label: wang2011-geometric
    params: *bits
    calibrate: *geometric
  - name: wang2011_moments
    label: wang2011-perceptual
    params: *bits
    calibrate: *perceptual
keys: 5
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
