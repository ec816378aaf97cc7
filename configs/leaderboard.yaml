# The leaderboard sweep (issues 17 and 24, docs/leaderboard.md): every built-in method of `meshmark methods`
# under both protocols of Wang et al. 2010 (../shared/docs/wang2010-protocol.md), on its Bunny and Venus.
#   Geometric  - strength calibrated to d_MRMS = 0.005, 0.01, 0.02 and 0.04 % of the diagonal (mrms targets
#                0.00005 ... 0.0004; 0.02 % is the benchmark's own): one league with four targets, so the page
#                draws the robustness-distortion trade-off per method and ranks by the area under it;
#   Perceptual - strength calibrated to MSDM2 = 0.15.
# A label is `method@target`, except at 0.02 % where it stays `method-geometric`, the label of the one-target run of
# issue 17, so its rows can be compared with that run's. The
# page joins the targets of one method into a curve by the labels' common start (`beat`, `cho-mean`, ...).
# 64-bit payload, 5 keys (= trials with random payloads and keys), the benchmark's attack levels (as
# configs/wang2010.yaml). Methods: the seed paper's average_normal as written (faithful, configs/paper-beat.yaml) and
# the setting that beats it (beat, same file; alpha is calibrated here), Cho 2007 mean and variance, Ohbuchi 2002
# spectral, Wang 2011 moments (defaults of `meshmark methods`, alpha calibrated).
# 6 methods x 5 targets x 2 models x 5 keys = 300 embeddings, 6900 cells. No attack metrics: a blind attack's
# distortion does not depend on the method being ranked, and measuring it against every watermarked mesh was 43 % of
# the run (issue 27's profile); configs/wang2010.yaml and configs/adversary.yaml measure it. About an hour on 2 cores
# (2026-12-17: 4902 of the cells in 2512 s with --jobs 2, the rest resumed from the cell store):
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
    label: faithful@0.005
    params: &faithful {n_bits: 64, capacity: 0.05, exclusion_rings: 2}
    calibrate: &g005 {metric: mrms, target: 0.00005}
  - name: average_normal
    label: faithful@0.01
    params: *faithful
    calibrate: &g01 {metric: mrms, target: 0.0001}
  - name: average_normal
    label: faithful-geometric
    params: *faithful
    calibrate: &g02 {metric: mrms, target: 0.0002}
  - name: average_normal
    label: faithful@0.04
    params: *faithful
    calibrate: &g04 {metric: mrms, target: 0.0004}
  - name: average_normal
    label: faithful-perceptual
    params: *faithful
    calibrate: &perceptual {metric: msdm2, target: 0.15}
  - name: average_normal
    label: beat@0.005
    params: &beat {n_bits: 64, capacity: 0.05, exclusion_rings: 2, shape: bump, bump_rings: 2, spread: 8,
              frame_fit: procrustes_all, align: icp_refine}
    calibrate: *g005
  - name: average_normal
    label: beat@0.01
    params: *beat
    calibrate: *g01
  - name: average_normal
    label: beat-geometric
    params: *beat
    calibrate: *g02
  - name: average_normal
    label: beat@0.04
    params: *beat
    calibrate: *g04
  - name: average_normal
    label: beat-perceptual
    params: *beat
    calibrate: *perceptual
  - name: cho2007_mean
    label: cho-mean@0.005
    params: &bits {n_bits: 64}
    calibrate: *g005
  - name: cho2007_mean
    label: cho-mean@0.01
    params: *bits
    calibrate: *g01
  - name: cho2007_mean
    label: cho-mean-geometric
    params: *bits
    calibrate: *g02
  - name: cho2007_mean
    label: cho-mean@0.04
    params: *bits
    calibrate: *g04
  - name: cho2007_mean
    label: cho-mean-perceptual
    params: *bits
    calibrate: *perceptual
  - name: cho2007_variance
    label: cho-variance@0.005
    params: *bits
    calibrate: *g005
  - name: cho2007_variance
    label: cho-variance@0.01
    params: *bits
    calibrate: *g01
  - name: cho2007_variance
    label: cho-variance-geometric
    params: *bits
    calibrate: *g02
  - name: cho2007_variance
    label: cho-variance@0.04
    params: *bits
    calibrate: *g04
  - name: cho2007_variance
    label: cho-variance-perceptual
    params: *bits
    calibrate: *perceptual
  - name: ohbuchi2002_spectral
    label: ohbuchi@0.005
    params: *bits
    calibrate: *g005
  - name: ohbuchi2002_spectral
    label: ohbuchi@0.01
    params: *bits
    calibrate: *g01
  - name: ohbuchi2002_spectral
    label: ohbuchi-geometric
    params: *bits
    calibrate: *g02
  - name: ohbuchi2002_spectral
    label: ohbuchi@0.04
    params: *bits
    calibrate: *g04
  - name: ohbuchi2002_spectral
    label: ohbuchi-perceptual
    params: *bits
    calibrate: *perceptual
  - name: wang2011_moments
    label: wang2011@0.005
    params: *bits
    calibrate: *g005
  - name: wang2011_moments
    label: wang2011@0.01
    params: *bits
    calibrate: *g01
  - name: wang2011_moments
    label: wang2011-geometric
    params: *bits
    calibrate: *g02
  - name: wang2011_moments
    label: wang2011@0.04
    params: *bits
    calibrate: *g04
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
attack_metrics: []
# Null hypotheses (issue 35, docs/detection-statistics.md): per cell one unwatermarked original under the same
# attack and one wrong key: 6900 H1 + 6900 + 6900 null rows = 20700 rows; 230 null rows per setting (115 cells),
# enough for a threshold at FPR 1 % (2 null rows above it), not at 0.1 % (needs 1000: the largest null rho then).
null_runs: {unwatermarked: true, wrong_keys: 1}
