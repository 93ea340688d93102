# The paper's Sec. 5.1 car and bridge run like the TTB-2D peer (shared/reference/ttb2d-paper-car.csv):
# many modes (the peer's FE beam carries all of its modes), Newmark average acceleration, smooth track
# and 1 mm cosine dips of 1, 3 and 10 m with the deepest point at midspan, 27.78 m/s.
# n = 15 at dt = 5e-5 s: 12.5 steps per period of mode 15 (1.6 kHz).  Histories are kept so that the
# comparison report can low-pass the contact force at 80 Hz as the peer's table does.
name: paper-ttb2d-compare
description: Paper car and bridge, n = 15, Newmark, dt = 5e-5 s, smooth and 1, 3, 10 m dips (TTB-2D cases).
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}
speed: 27.78
irregularity: {kind: smooth}
solver: {method: newmark, dt: 5.0e-5, modes: 15}
histories: true
grid:
  irregularity:
    - {kind: smooth}
    - {kind: cosine-dip, depth: 1.0e-3, length: 1.0, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 3.0, position: 10.0}
    - {kind: cosine-dip, depth: 1.0e-3, length: 10.0, position: 10.0}
