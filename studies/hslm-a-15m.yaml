# HSLM-A1..A10 (EN 1991-2 universal trains, moving forces) over a 15 m simply supported
# prestressed-concrete deck from 40 m/s to 1.2 x 300 km/h = 100 m/s.
# The deck is illustrative (chosen by us, not a real bridge): 20 t/m including ballast and
# n0 = 9.0 Hz (I = m (2 L^2 n0 / pi)^2 / E), inside the EN 1991-2 Figure 6.10 band for 15 m
# (5.33-12.5 Hz, computed in the check).  Damping: Table 6.6 lower limit, the same on every
# mode (modal); three modes (the greatest of 30 Hz, 1.5 n0 and the third mode); deck peaks
# over 25 sections and a free-vibration tail of three first-mode periods; the sweep is refined
# at 0.1 m/s around each train's acceleration peak.
# Check the code figures against the standard before design use.
name: hslm-a-15m
description: "Illustrative 15 m prestressed-concrete deck (our choice, not a real bridge): 20 t/m, n0 = 9.0 Hz; HSLM-A1..A10, 40-100 m/s."
vehicle: {kind: hslm-a, train: A1}
bridge: {span: 15.0, E: 3.5e10, I: 0.9496689798, mass: 20000.0, damping: en1991-table-6.6,
         type: prestressed, track: ballasted, damping_model: modal}
speed: 40.0
solver: {method: wilson-theta, theta: 1.4, dt: 0.001, modes: 3, tail: auto}
grid:
  vehicle.train: [A1, A2, A3, A4, A5, A6, A7, A8, A9, A10]
  speed: {start: 40.0, stop: 100.0, step: 0.5}
refine: {metric: deck_acc_max, peaks: 1, width: 1.0, step: 0.1}
