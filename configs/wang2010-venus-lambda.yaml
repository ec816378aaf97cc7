# Smoothing λ against the Wang et al. 2010 page (issue 22, item 2): configs/wang2010-venus.yaml
# restricted to the smoothing attack at the published iteration counts, under the tool's deformation
# factor 0.03 (MEPP v1 Various_Processing, Smoothing dialog default) and the 0.1 of our configs.
# Same seed, keys and calibration as wang2010-venus.yaml (its λ = 0.1 cells are that run's):
#   Cho 2007       Perceptual: MSDM 0.19 (we calibrate MSDM2)   Geometric: d_MRMS 0.012 % of the diagonal
#   Wang 2011      Perceptual: MSDM 0.14 (we calibrate MSDM2)   Geometric: d_MRMS 0.018 %
# Both of Cho's methods, 64-bit payload, 5 keys. Results: docs/benchmark-reproduction.md, "Smoothing λ".
# meshmark run configs/wang2010-venus-lambda.yaml --jobs 1
# python examples/benchmark_reproduction.py --smoothing results/wang2010-venus-lambda
name: wang2010-venus-lambda
output: results/wang2010-venus-lambda
seed: 2010
trials: 1
jobs: 2
models:
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
methods:
  - name: cho2007_mean
    label: cho-I-perceptual
    params: &bits {n_bits: 64}
    calibrate: {metric: msdm2, target: 0.19}
  - name: cho2007_mean
    label: cho-I-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00012}
  - name: cho2007_variance
    label: cho-II-perceptual
    params: *bits
    calibrate: {metric: msdm2, target: 0.19}
  - name: cho2007_variance
    label: cho-II-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00012}
  - name: wang2011_moments
    label: wang2011-perceptual
    params: *bits
    calibrate: {metric: msdm2, target: 0.14}
  - name: wang2011_moments
    label: wang2011-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00018}
keys: 5
attacks:
  - name: smooth_laplacian
    levels: {lambda_: [0.03, 0.1], iterations: [5, 10, 30, 50]}
metrics: [mrms, hausdorff, msdm2]
attack_metrics: [mrms]
