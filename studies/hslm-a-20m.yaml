# HSLM-A1..A10 (EN 1991-2 universal trains, moving forces) over a 20 m simply supported
# prestressed-concrete deck, first frequency about 5 Hz, from 40 m/s to 1.2 x 300 km/h = 100 m/s.
# Damping from EN 1991-2 Table 6.6; three modes (the greatest of 30 Hz, 1.5 n0 and the third mode);
# the sweep is refined at 0.1 m/s around each train's acceleration peak.
# Check the code figures against the standard before design use.
name: hslm-a-20m
vehicle: {kind: hslm-a, train: A1}
bridge: {span: 20.0, E: 3.5e10, I: 0.83373, mass: 18000.0, damping: en1991-table-6.6, type: prestressed, track: ballasted}
speed: 40.0
solver: {method: wilson-theta, theta: 1.4, dt: 0.001, modes: 3}
grid:
  vehicle.train: [A1, A2, A3, A4, A5, A6, A7, A8, A9, A10]
  speed: {start: 40.0, stop: 100.0, step: 0.5}
refine: {metric: bridge_mid_acc_max, peaks: 1, width: 1.0, step: 0.1}
