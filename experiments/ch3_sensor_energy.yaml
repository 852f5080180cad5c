# Thesis ch. 3, Fig. "energy": the sensors' energy against J and I. Claim (no numbers): for a
# given I the energy grows with J; more UAVs schedule more sensors and raise it. The same
# trials as ch3_sensors_uavs_tradeoff.yaml (share a --store).
name: ch3_sensor_energy
thesis: "ch. 3, Fig. energy (sensor energy vs J and I)"
claim: >-
  For a given number of UAVs the sensors' energy consumption increases with the number of
  sensors; more UAVs schedule more sensors to transmit and raise it.
scenario: madrl_sa_paper
sweep:
  sensors.count: [20, 40, 60, 80, 100, 120]
  fleet.count: [3, 5, 10]
policies:
  - {name: madrl_sa, algo: madrl_sa, episodes: 1000}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: line, x: sensors.count, y: sensor_energy_j, series: [fleet.count],
         title: "ch. 3: MADRL-SA sensor energy, J x I"}
checks:
  - text: "I=10: J 20 -> 120"
    metric: sensor_energy_j
    of: {sensors.count: 120, fleet.count: 10}
    against: {sensors.count: 20, fleet.count: 10}
    expect: higher
  - text: "J=100: I 3 -> 10"
    metric: sensor_energy_j
    of: {sensors.count: 100, fleet.count: 10}
    against: {sensors.count: 100, fleet.count: 3}
    expect: higher
