# Issue 38: both published Venus rows of Wang et al. 2010 on a Venus of the benchmark's density that
# is not a subdivision surface. The stand-in of configs/wang2010-venus-100k.yaml is two Loop steps
# (then a decimation): a further Loop or √3 step hardly moves it (d_MRMS 0.0013 % against 0.0142 % on
# our 14.3 k Venus), which flatters every method's subdivision and smoothing cells. No public copy
# of the benchmark's own Venus (100,759 v) was found. This one is an isotropic remeshing of ours
# (reprojected onto its surface) decimated to exactly 100,759 vertices / 201,514 faces (closed,
# genus 0; derived files, kept out of git); one Loop step moves it by d_MRMS 0.0034 %:
#   meshmark attack ../shared/models/venus_jigsaw_remesh_14303v_28602f.stl remesh --seed 0 --param target_edge=0.0031 --out results/venus-100k/venus_remesh.ply
#   meshmark attack results/venus-100k/venus_remesh.ply simplify --seed 0 --param faces_removed=0.0790878347500229 --param preserve_topology=true --out results/venus-100k/venus_100k_remesh.ply
#   meshmark run configs/wang2010-venus-100k-remesh.yaml --jobs 1
# Everything else as in configs/wang2010-venus-100k.yaml (same seed, keys, methods, attacks, metrics).
name: wang2010-venus-100k-remesh
output: results/wang2010-venus-100k-remesh/run
seed: 2010
trials: 1
jobs: 1
models:
  - ../results/venus-100k/venus_100k_remesh.ply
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
