# The shell + awk method next to the seed paper's, on the embedded cow (run from the repository root:
# the templates name the tool by a path relative to the current folder).
#   meshmark run examples/awk-method/sweep.yaml --out results/awkmark
name: awkmark
seed: 1
models: [pymeshlab:cow]
methods:
  - name: average_normal
  - name: command
    label: awkmark
    params:
      embed: "examples/awk-method/awkmark embed {input} {output} {key} {payload}"
      extract: "examples/awk-method/awkmark extract {tested} {original} {key} {n_bits}"
      blind: false
      n_bits: 16
      format: "off"       # quoted: YAML reads a bare off as false
keys: 2
attacks:
  - name: none
  - name: noise_uniform
    levels: {amplitude: [0.0005, 0.002]}
  - name: quantize
    levels: {bits: [10]}
  - name: simplify          # awkmark needs the original's vertex ids: these cells are its error rows
    levels: {faces_removed: [0.1]}
metrics: [mrms]
attack_metrics: [mrms]
null_runs: {wrong_keys: 1}
