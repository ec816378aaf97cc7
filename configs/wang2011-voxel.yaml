# Issue 23: the paper claims robustness to conversion into voxels. wang2011_moments at the published
# Geometric distortion of the Wang row (d_MRMS 0.018 %), slices over the moments (the default) and
# over the vertex extent (before), on our 14.3 k Venus, under voxelisation + marching cubes and a
# simulated print-and-scan (screened Poisson). Each attacked mesh is large (minutes a cell).
#   meshmark run configs/wang2011-voxel.yaml --jobs 1
name: wang2011-voxel
output: results/wang2011-voxel
seed: 2023
trials: 1
models:
  - ../../shared/models/venus_jigsaw_remesh_14303v_28602f.stl
methods:
  - name: wang2011_moments
    label: moments
    params: {n_bits: 64}
    calibrate: {metric: mrms, target: 0.00018}
  - name: wang2011_moments
    label: extent
    params: {n_bits: 64, z_range: extent}
    calibrate: {metric: mrms, target: 0.00018}
keys: 2
attacks:
  - name: voxel_remesh
  - name: rescan
metrics: [mrms]
attack_metrics: []
