# Thesis ch. 4, Fig. 5: MF-HPPO's trajectories of 20 UAVs over normal, square and uniform
# sensor layouts (J=100). The claim is qualitative: the tracks follow the layout (centred for
# the normal one, wider for square and uniform).
name: ch4_trajectories
thesis: "ch. 4, Fig. 5 (trajectories over three layouts)"
claim: >-
  The UAVs' trajectories follow the sensor distribution: focused on the centre for the
  normal layout, a wider range for the square one, wide-area tracks for the uniform one.
scenario: mfhppo_paper
sweep:
  sensors.layout: [normal, square, uniform]
policies:
  - {name: mf_hppo, algo: mf_hppo, episodes: 3000}
seeds: [0]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: trajectories, series: [sensors.layout], title: "ch. 4: MF-HPPO, I=20"}
