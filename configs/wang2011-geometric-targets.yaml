# Issue 23: at which embedding distortion does our reading of Wang et al. 2011 read the Geometric row
# that the Wang et al. 2010 page published at d_MRMS 0.018 %? wang2011_moments on the Venus of the
# benchmark's density calibrated to d_MRMS 0.009, 0.0045 and 0.00225 % of the diagonal, with the model,
# seed, keys (2), attacks (the tool's definitions, λ = 0.1) and metrics of configs/wang2010-venus-100k.yaml,
# whose wang2011-geometric row is the same method at 0.018 %.
#   meshmark run configs/wang2011-geometric-targets.yaml --jobs 1
#   python examples/benchmark_reproduction.py --targets results/wang2011-geometric-targets
name: wang2011-geometric-targets
output: results/wang2011-geometric-targets
seed: 2010
trials: 1
jobs: 2
models:
  - ../results/venus-100k/venus_100k.ply
methods:
  - name: wang2011_moments
    label: wang2011@0.009
    params: &bits {n_bits: 64}
    calibrate: {metric: mrms, target: 0.00009}
  - name: wang2011_moments
    label: wang2011@0.0045
    params: *bits
    calibrate: {metric: mrms, target: 0.000045}
  - name: wang2011_moments
    label: wang2011@0.00225
    params: *bits
    calibrate: {metric: mrms, target: 0.0000225}
keys: 2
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
    levels: {relax: in_place}
  - name: subdivide_loop
    levels: {rule: cgal3}
metrics: [mrms, msdm]
attack_metrics: []
