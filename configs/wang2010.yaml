# The Wang et al. 2010 benchmark protocol (../shared/docs/wang2010-protocol.md), for any method and
# model: 64-bit payload, 5 trials with random payloads and keys (keys: 5, one attack trial each),
# the benchmark's levels for every attack, and both protocols:
#   Geometric  - strength calibrated to d_MRMS = 0.02 % of the diagonal (mrms target 0.0002);
#   Perceptual - strength calibrated to MSDM = 0.15 (MSDM 2006 as the tool computes it; MSDM2 measured too).
# Models: the 34.8 k hole-filled Bunny (the benchmark's count) and Venus (a remesh of the
# benchmark's Venus), from ../shared/models (paths relative to this file).
# meshmark run configs/wang2010.yaml && meshmark report results/wang2010
name: wang2010
output: results/wang2010
seed: 2010
trials: 1
jobs: 2
models:
  - ../../shared/models/bunny_holefilled_34835v_69666f_pmpdata.off
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
methods:
  - name: average_normal
    label: paper-geometric
    params: {n_bits: 64, capacity: 0.05}
    calibrate: {metric: mrms, target: 0.0002}
  - name: average_normal
    label: paper-perceptual
    params: {n_bits: 64, capacity: 0.05}
    calibrate: {metric: msdm, target: 0.15}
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
  - name: simplify_lindstrom_turk   # the tool's CGAL edge collapse, stopped at an edge count
    levels: {edges_removed: [0.1, 0.3, 0.5, 0.7, 0.9]}
metrics: [mrms, hausdorff, msdm, msdm2]
attack_metrics: [mrms]
