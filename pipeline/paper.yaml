# The declared steps that regenerate results/ from studies/ (run: vbi-study reproduce).
# studies -> tables -> figures -> comparison report.  Paths are relative to the repository.
steps:
  - run: studies/paper-section4.yaml
  - run: studies/paper-table1.yaml
  - run: studies/paper-table1-converged.yaml
  - run: studies/paper-table2.yaml
  - run: studies/paper-table2-converged.yaml
  - run: studies/paper-ttb2d-compare.yaml
  - table: {result: paper-table1, by: solver_modes, reference: paper-table1, output: tables/table1}
  - table: {result: paper-table1-converged, by: solver_modes, reference: paper-table1, output: tables/table1-converged}
  - table: {result: paper-table2, by: irregularity_length, reference: paper-table2, output: tables/table2}
  - table: {result: paper-table2-converged, by: irregularity_length, reference: paper-table2, output: tables/table2-converged}
  - figure: {result: paper-section4, channels: [car_disp], output: figures/fig3-sprung-mass-displacement.png, title: "Fig. 3: vertical displacement of the sprung mass"}
  - figure: {result: paper-section4, channels: [car_acc], output: figures/fig4-sprung-mass-acceleration.png, title: "Fig. 4: vertical acceleration of the sprung mass"}
  - figure: {result: paper-section4, channels: [bridge_mid_disp], output: figures/fig5-midspan-displacement.png, title: "Fig. 5: vertical displacement of the midpoint of the beam"}
  - figure: {result: paper-section4, channels: [bridge_mid_acc], output: figures/fig6-midspan-acceleration.png, title: "Fig. 6: vertical acceleration of the midpoint of the beam"}
  - comparison: {output: comparison.md, peer: {result: paper-ttb2d-compare, table: ttb2d-paper-car}}
  - report: {result: paper-table1, output: reports/paper-table1.html}
  - report: {result: paper-table2, output: reports/paper-table2.html}
