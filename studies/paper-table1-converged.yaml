# Lou & Zeng (2007) Section 5.1 / Table 1: effect of the number of beam modes.
name: paper-table1-converged
description: Freight car over the 20 m bridge, smooth surface, 27.78 m/s, n = 1, 3, 5, 15 modes.
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}          # span 20 m, E 2.943e10 Pa, I 3.81 m4, 3.4088e4 kg/m, zeta 0.025
speed: 27.78
irregularity: {kind: smooth}
solver: {method: wilson-theta, theta: 1.4, dt: 3.125e-4, modes: 1}   # halving it moves every peak < 0.1 %
histories: false
grid:
  solver.modes: [1, 3, 5, 15]
reference: {table: paper-table1, by: solver_modes}
