# Both published rows of the Wang et al. 2010 benchmark on Venus, side by side with ours
# (issue 14; docs/benchmark-reproduction.md puts every cell beside the published one).
# Each method runs under both protocols, its strength calibrated per key to the embedding
# distortion the benchmark published for that method and protocol (../shared/docs/wang2010-protocol.md):
#   Cho 2007       Perceptual: MSDM 0.19            Geometric: d_MRMS 0.012 % of the diagonal
#   Wang 2011      Perceptual: MSDM 0.14            Geometric: d_MRMS 0.018 %
# Under the tool's definitions (issue 22): Perceptual calibrated on MSDM (2006, `msdm`, equal to MEPP v1's
# component), Loop and √3 as CGAL 3.x made them (rule: cgal3, relax: in_place); MSDM2 is measured too.
# The benchmark does not say which of Cho's two methods it ran: both are here. 64-bit payload,
# 5 keys, the published attacks and levels (the results page publishes no simplification row).
# meshmark run configs/wang2010-venus.yaml && meshmark report results/wang2010-venus
name: wang2010-venus
output: results/wang2010-venus
seed: 2010
trials: 1
jobs: 2
models:
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
methods:
  - name: cho2007_mean
    label: cho-I-perceptual
    params: &bits {n_bits: 64}
    calibrate: {metric: msdm, target: 0.19}
  - name: cho2007_mean
    label: cho-I-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00012}
  - name: cho2007_variance
    label: cho-II-perceptual
    params: *bits
    calibrate: {metric: msdm, target: 0.19}
  - name: cho2007_variance
    label: cho-II-geometric
    params: *bits
    calibrate: {metric: mrms, target: 0.00012}
  - name: wang2011_moments
    label: wang2011-perceptual
    params: *bits
    calibrate: {metric: msdm, target: 0.14}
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
  # λ = 0.1: the page's Cho rows fit it better than the tool's dialog default 0.03 on our Venus
  # (docs/benchmark-reproduction.md, "Smoothing λ"); the tool-default variant, run by
  # configs/wang2010-venus-lambda.yaml:  levels: {lambda_: 0.03, iterations: [5, 10, 30, 50]}
  - name: smooth_laplacian
    levels: {lambda_: 0.1, iterations: [5, 10, 30, 50]}
  - name: quantize
    levels: {bits: [11, 10, 9, 8, 7]}
  - name: subdivide_midpoint
  - name: subdivide_sqrt3     # the tool's CGAL 3.x Sqrt3_1step (docs/attacks.md)
    levels: {relax: in_place}
  - name: subdivide_loop      # the tool's CGAL 3.x Loop_mask_3 (docs/attacks.md)
    levels: {rule: cgal3}
metrics: [mrms, hausdorff, msdm, msdm2]
attack_metrics: [mrms]
