# A million vertices through configs/wang2010-quick.yaml's attacks (issue 15, docs/performance.md).
# The model is the synthetic bumpy torus of benchmarks/bench_methods.py (1,000,000 vertices,
# 2,000,000 faces), written first:
#   python -c "import sys; sys.path.insert(0, 'benchmarks'); from bench_methods import bumpy_torus; \
#              from watermark.mesh import save_mesh; save_mesh(bumpy_torus(), 'results/scale/torus1m.ply')"
#   /usr/bin/time -v meshmark run benchmarks/million.yaml
# One key and a fixed strength (no calibration): the point is memory and time per attack cell.
name: million
output: results/scale/million
seed: 2010
trials: 1
jobs: 1
models: [../results/scale/torus1m.ply]
methods:
  - name: average_normal
    params: {n_bits: 64, capacity: 0.05, alpha: 0.002}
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
metrics: [mrms, hausdorff]
attack_metrics: [mrms]
