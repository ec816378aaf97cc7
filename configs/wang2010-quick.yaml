# The Wang et al. 2010 protocol (../shared/docs/wang2010-protocol.md), reduced: the embedded default
# bunny, 2 keys (= trials with random payloads and keys), geometric protocol only.
# meshmark run configs/wang2010-quick.yaml && meshmark report results/wang2010-quick
name: wang2010-quick
output: results/wang2010-quick
seed: 2010
trials: 1
jobs: 2
models: [pymeshlab:bunny]
methods:
  - name: average_normal
    label: paper-geometric
    params: {n_bits: 64, capacity: 0.05}
    calibrate: {metric: mrms, target: 0.0002}
keys: 2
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
