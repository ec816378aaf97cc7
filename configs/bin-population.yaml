# How Cho 2007's BER depends on the vertices per bin (issue 14, docs/benchmark-reproduction.md).
# Our Venus has 14.3 k vertices (about 220 per bin of a 64-bit payload), the benchmark's 100.8 k
# (about 1,500 per bin). The same Venus at two more resolutions (Loop subdivision, which keeps the
# shape up to its smoothing), and the 134 k Igea at the benchmark's scale, all at the distortion of
# the benchmark's Cho row (Geometric protocol: d_MRMS 0.012 %), under the attacks it publishes.
# First make the subdivided models (they are derived files, kept out of git under results/):
#   meshmark attack ../shared/models/venus_jigsaw_remesh_14303v_28602f.stl subdivide_loop --out results/bin-population/venus_loop1.ply
#   meshmark attack results/bin-population/venus_loop1.ply subdivide_loop --out results/bin-population/venus_loop2.ply
#   meshmark run configs/bin-population.yaml
name: bin-population
output: results/bin-population/run
seed: 2010
trials: 1
jobs: 2
models:
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
  - ../results/bin-population/venus_loop1.ply
  - ../results/bin-population/venus_loop2.ply
  - ../../shared/models/igea_134345v_268686f_derived_from_tristrips.ply
methods:
  - name: cho2007_mean
    label: cho-I-geometric
    params: &bits {n_bits: 64}
    calibrate: &geometric {metric: mrms, target: 0.00012}
  - name: cho2007_variance
    label: cho-II-geometric
    params: *bits
    calibrate: *geometric
keys: 5
attacks:
  - name: noise_uniform
    levels: {amplitude: [0.0005, 0.001, 0.003, 0.005]}
  - name: smooth_laplacian
    levels: {lambda_: 0.1, iterations: [5, 10, 30, 50]}
  - name: quantize
    levels: {bits: [11, 10, 9, 8, 7]}
metrics: [mrms]
attack_metrics: []
