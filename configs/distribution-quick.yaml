# The distribution attacks (issue 13, docs/distribution.md), reduced: the embedded default bunny,
# one key, the three methods at the Geometric protocol's d_MRMS (0.02 % of the diagonal), the
# everyday settings and the ends of each range of configs/distribution.yaml.
# meshmark run configs/distribution-quick.yaml && meshmark report results/distribution-quick
name: distribution-quick
output: results/distribution-quick
seed: 13
trials: 1
jobs: 2
models: [pymeshlab:bunny]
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
keys: 1
attacks:
  - name: none
  - name: float32
  - name: gltf
  - name: obj_text
    levels: {digits: [8, 6, 4]}
  - name: draco
    levels: {quantization_bits: [16, 14, 11, 8]}
  - name: rescan
    levels: {noise: [0.0, 0.001]}
  - name: voxel_remesh
    levels: {resolution: [256, 64]}
metrics: [mrms, hausdorff]
attack_metrics: [mrms]
