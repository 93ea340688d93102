# Lou & Zeng (2007) Section 5.2 / Table 2: isolated cosine dip r = a/2 (1 - cos 2 pi x / la),
# a = 1 mm, deepest point at midspan, one mode, the paper's dt = 0.005 s.
# At 27.78 m/s this dt crosses a 0.5 m dip in 3.6 steps: the short dips are under-resolved
# (see paper-table2-converged.yaml and results/comparison.md).
name: paper-table2
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}
speed: 27.78
irregularity: {kind: cosine-dip, depth: 1.0e-3, length: 0.5, position: 10.0}
solver: {method: wilson-theta, theta: 1.4, dt: 0.005, modes: 1}
grid:
  irregularity:
    - {kind: cosine-dip, depth: 1.0e-3, length: 0.5, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 1.0, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 1.5, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 3.0, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 7.0, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 8.5, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 10.0, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 12.0, position: 10.0}
    - {kind: smooth}
reference: {table: paper-table2, by: irregularity_length}
