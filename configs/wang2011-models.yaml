# Issue 38: wang2011_moments beyond the Venus. The Geometric protocol of Wang et al. 2010 (d_MRMS
# 0.018 % of the diagonal, 64 bits, calibrated per key) on four real closed models of ../shared/models
# (Horse scan, Elephant, the hole-filled Bunny, Armadillo), 3 keys, under the attacks where the
# method read near chance before the candidate rule of issue 38 (Loop and √3 as the benchmark's tool
# runs them, 5 umbrella steps at the tool's default λ 0.03, uniform noise 0.1 %), and the two
# geometric invariances; beside it the face-count rule of before (min_efficiency 0).
# docs/wang2011-method.md, "Candidate cells", has the table.
#   meshmark run configs/wang2011-models.yaml --jobs 1
name: wang2011-models
output: results/wang2011-models/run
seed: 2038
trials: 1
jobs: 1
models:
  - ../../shared/models/horse_cyberware_48485v_96966f.ply
  - ../../shared/models/elephant_aimatshape_20007v_40022f_pmpdata.off
  - ../../shared/models/bunny_holefilled_34835v_69666f_pmpdata.off
  - ../../shared/models/armadillo_43243v_86482f_libigl.obj
methods:
  - name: wang2011_moments
    label: wang2011-geometric
    params: {n_bits: 64}
    calibrate: {metric: mrms, target: 0.00018}
  - name: wang2011_moments    # the face-count candidates before issue 38
    label: wang2011-face-count
    params: {n_bits: 64, min_efficiency: 0}
    calibrate: {metric: mrms, target: 0.00018}
keys: 3
attacks:
  - name: similarity
  - name: reorder
  - name: noise_uniform
    levels: {amplitude: 0.001}
  - name: smooth_laplacian
    levels: {lambda_: 0.03, iterations: 5}
  - name: subdivide_sqrt3     # the tool's CGAL 3.x Sqrt3_1step (docs/attacks.md)
    levels: {relax: in_place}
  - name: subdivide_loop      # the tool's CGAL 3.x Loop_mask_3 (docs/attacks.md)
    levels: {rule: cgal3}
metrics: [mrms]
attack_metrics: []
