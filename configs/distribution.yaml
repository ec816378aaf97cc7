# The distribution attacks (issue 13, docs/distribution.md): what happens to a watermark when the
# model is published today. The three methods at the Geometric protocol's strength (d_MRMS =
# 0.02 % of the diagonal, as configs/wang2010.yaml), 64-bit payloads, 5 keys, against every
# distribution attack over a range of strengths: storage (float32, glTF), OBJ text 8 -> 4
# significant digits, Draco 16 -> 8 quantisation bits, print and scan (rescan noise 0 -> 0.1 % of
# the diagonal) and voxel remeshing 512 -> 64 cells. Models as configs/wang2010.yaml.
# meshmark run configs/distribution.yaml && meshmark report results/distribution
name: distribution
output: results/distribution
seed: 13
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
  - name: cho2007_mean
    label: cho-mean-geometric
    params: {n_bits: 64}
    calibrate: {metric: mrms, target: 0.0002}
  - name: cho2007_variance
    label: cho-variance-geometric
    params: {n_bits: 64}
    calibrate: {metric: mrms, target: 0.0002}
keys: 5
attacks:
  - name: none
  - name: float32
  - name: gltf
  - name: obj_text
    levels: {digits: [8, 7, 6, 5, 4]}
  - name: draco
    levels: {quantization_bits: [16, 14, 12, 11, 10, 8]}
  - name: rescan
    levels: {noise: [0.0, 0.0002, 0.0005, 0.001]}
  - name: voxel_remesh
    levels: {resolution: [512, 256, 128, 64]}
metrics: [mrms, hausdorff]
attack_metrics: [mrms]
