# Thesis ch. 3, Fig. "packet": the trade-off between the numbers of sensors J and UAVs I.
# Claim (no numbers): more sensors raise the packet loss (overflow comes sooner), more UAVs
# lower it (sensors are served in parallel). Its trials are those of ch3_sensor_energy.yaml:
# run both with one --store and they are trained once.
name: ch3_sensors_uavs_tradeoff
thesis: "ch. 3, Fig. packet (J x I trade-off)"
claim: >-
  A larger number of sensors expedites buffer overflows and increases the packet loss;
  more UAVs schedule sensors in parallel and reduce it.
scenario: madrl_sa_paper
sweep:
  sensors.count: [20, 40, 60, 80, 100, 120]
  fleet.count: [3, 5, 10]
policies:
  - {name: madrl_sa, algo: madrl_sa, episodes: 1000}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: line, x: sensors.count, y: packet_loss, series: [fleet.count],
         title: "ch. 3: MADRL-SA packet loss, J x I"}
checks:
  - text: "I=10: J 20 -> 120"
    metric: packet_loss
    of: {sensors.count: 120, fleet.count: 10}
    against: {sensors.count: 20, fleet.count: 10}
    expect: higher
  - text: "J=100: I 3 -> 10"
    metric: packet_loss
    of: {sensors.count: 100, fleet.count: 10}
    against: {sensors.count: 100, fleet.count: 3}
    expect: lower
