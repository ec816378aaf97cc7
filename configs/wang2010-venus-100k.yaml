# Both published Venus rows of Wang et al. 2010 on a Venus of the benchmark's density (issue 22):
# the benchmark's Venus has 100,759 vertices, ours 14,303; umbrella smoothing and Loop/√3 move a
# vertex in proportion to its edge lengths, so the same attack is stronger on the coarse mesh.
# A deterministic stand-in of exactly 100,759 vertices (closed, genus kept), made from ours by two
# Loop subdivisions and a quadric decimation to 201,514 faces (derived files, kept out of git):
#   meshmark attack ../shared/models/venus_jigsaw_remesh_14303v_28602f.stl subdivide_loop --seed 0 --out results/venus-100k/venus_loop1.ply
#   meshmark attack results/venus-100k/venus_loop1.ply subdivide_loop --seed 0 --out results/venus-100k/venus_loop2.ply
#   meshmark attack results/venus-100k/venus_loop2.ply simplify --seed 0 --param faces_removed=0.5596592895601706 --param preserve_topology=true --out results/venus-100k/venus_100k.ply
#   meshmark run configs/wang2010-venus-100k.yaml
# The tool's definitions as in configs/wang2010-venus.yaml, with 2 keys (the 100 k embeddings and
# MSDM calibrations cost about 7x the 14.3 k ones) and both λ readings of the smoothing.
name: wang2010-venus-100k
output: results/wang2010-venus-100k/run
seed: 2010
trials: 1
jobs: 2
models:
  - ../results/venus-100k/venus_100k.ply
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
keys: 2
attacks:
  - name: similarity
  - name: reorder
  - name: noise_uniform
    levels: {amplitude: [0.0005, 0.001, 0.003, 0.005]}
  - name: smooth_laplacian    # both readings of λ: the tool's dialog default 0.03 and 0.1
    levels: {lambda_: [0.03, 0.1], iterations: [5, 10, 30, 50]}
  - name: quantize
    levels: {bits: [11, 10, 9, 8, 7]}
  - name: subdivide_midpoint
  - name: subdivide_sqrt3     # the tool's CGAL 3.x Sqrt3_1step (docs/attacks.md)
    levels: {relax: in_place}
  - name: subdivide_loop      # the tool's CGAL 3.x Loop_mask_3 (docs/attacks.md)
    levels: {rule: cgal3}
metrics: [mrms, msdm]
attack_metrics: []
