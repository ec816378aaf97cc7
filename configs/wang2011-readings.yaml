# Issue 23: wang2011_moments with the slices over the vertex extent (before) and over the normalised
# volume moments (z_range: moments, the default), at the published Geometric distortion of the Wang
# row (d_MRMS 0.018 %, calibrated per key as in configs/wang2010-venus.yaml), on our 14.3 k Venus and
# its 57 k Loop refinement, under the attacks where the two readings part: smoothing (lambda 0.03, the
# benchmark tool's default, and 0.1, our configs'; ../shared/docs/wang2010-tool.md), the three
# subdivisions and noise 0.3 % (the conversions the paper claims robustness to are in
# configs/wang2011-voxel.yaml: 4 minutes a cell here). docs/wang2011-method.md has the tables.
#   meshmark attack ../shared/models/venus_jigsaw_remesh_14303v_28602f.stl subdivide_loop --seed 0 \
#       --out results/wang2011-readings/venus_loop1.ply
#   meshmark run configs/wang2011-readings.yaml --jobs 1
name: wang2011-readings
output: results/wang2011-readings/run
seed: 2023
trials: 1
models:
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
  - ../results/wang2011-readings/venus_loop1.ply
methods:
  - name: wang2011_moments
    label: extent
    params: {n_bits: 64, z_range: extent}
    calibrate: {metric: mrms, target: 0.00018}
  - name: wang2011_moments
    label: moments
    params: {n_bits: 64}
    calibrate: {metric: mrms, target: 0.00018}
keys: 2
attacks:
  - name: smooth_laplacian
    levels: {lambda_: [0.03, 0.1], iterations: [5, 10, 30, 50]}
  - name: subdivide_midpoint
  - name: subdivide_sqrt3
  - name: subdivide_loop
  - name: noise_uniform
    levels: {amplitude: 0.003}
metrics: [mrms]
attack_metrics: []
