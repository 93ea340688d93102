# Throughput benchmark: 10^6 crossings of the paper's freight car over the paper's bridge, five
# modes, speed x damping x dip length (10 000 x 5 x 20), summaries only, streamed to Parquet.
name: sweep-1m
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}
speed: 27.78
irregularity: {kind: cosine-dip, depth: 1.0e-3, length: 1.0, position: 10.0}
solver: {method: wilson-theta, theta: 1.4, dt: 0.005, modes: 5}
grid:
  speed: {start: 16.0, stop: 115.99, step: 0.01}
  bridge.damping_ratio: [0.005, 0.01, 0.015, 0.02, 0.025]
  irregularity.length: {linspace: [0.5, 10.0, 20]}
