# Lou & Zeng (2007) Section 4: verification against Olsson's modal method (Figs. 3-6).
# The 4-wheelset model in its degenerate limit L1 = L2 = Lt = 0 (load ratios 0.5, terms over
# Lt^2 dropped): a 5750 kg sprung mass on 2 x 7.975e5 N/m over a 30 m undamped beam, 1 mode.
name: paper-section4
vehicle: {preset: lou-zeng-2007-section4}
bridge: {preset: lou-zeng-2007-section4}
speed: 27.78
solver: {method: wilson-theta, theta: 1.4, dt: 0.005, modes: 1, tail: 0.0}   # the crossing only, as Figs. 3-6
histories: true
