# What each of the tool's definitions is worth (issue 22, item 5; docs/benchmark-reproduction.md, section 0):
# the settings of configs/wang2010-venus.yaml, with
#   - the Perceptual ones calibrated on MSDM2 (the "before" metric) as well as on MSDM (the tool's, in that config),
#   - Loop and √3 both as we read them before (rule: loop, relax: simultaneous) and as the tool made them.
# Every other attack level is the same in both configs and, for the same label, key and level, the same cell (one
# seed, one store key): copying that run's cell store here reuses them.
#   meshmark run configs/wang2010-venus.yaml --out results/wang2010-venus-tool --jobs 1
#   mkdir -p results/wang2010-venus-steps && cp -r results/wang2010-venus-tool/cells results/wang2010-venus-steps/
#   meshmark run configs/wang2010-venus-steps.yaml --jobs 1
#   python examples/benchmark_reproduction.py --steps results/wang2010-venus-steps
name: wang2010-venus-steps
output: results/wang2010-venus-steps
seed: 2010
trials: 1
jobs: 2
models:
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
methods:
  - name: cho2007_mean
    label: cho-I-perceptual-msdm2
    params: &bits {n_bits: 64}
    calibrate: {metric: msdm2, target: 0.19}
  - name: cho2007_mean
    label: cho-I-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00012}
  - name: cho2007_variance
    label: cho-II-perceptual-msdm2
    params: *bits
    calibrate: {metric: msdm2, target: 0.19}
  - name: cho2007_variance
    label: cho-II-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00012}
  - name: wang2011_moments
    label: wang2011-perceptual-msdm2
    params: *bits
    calibrate: {metric: msdm2, target: 0.14}
  - name: wang2011_moments
    label: wang2011-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00018}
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
    levels: {relax: [in_place, simultaneous]}
  - name: subdivide_loop
    levels: {rule: [cgal3, loop]}
metrics: [mrms, hausdorff, msdm, msdm2]
attack_metrics: [mrms]
