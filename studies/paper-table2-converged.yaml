# Lou & Zeng (2007) Section 5.2 / Table 2: isolated cosine dip r = a/2 (1 - cos 2 pi x / la),
# a = 1 mm, deepest point at midspan, one mode, converged dt = 6.25e-5 s (80 x finer).
name: paper-table2-converged
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}
speed: 27.78
irregularity: {kind: cosine-dip, depth: 1.0e-3, length: 0.5, position: 10.0}
solver: {method: wilson-theta, theta: 1.4, dt: 6.25e-5, modes: 1}   # halving it moves every peak < 0.1 %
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
