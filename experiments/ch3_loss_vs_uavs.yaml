# Thesis ch. 3, Fig. "increase": packet loss against I = 3..10 at J=40 for queue lengths
# D=20 and D=40, MADRL-SA against RSA. Claims: I 3 -> 10 cuts the loss by 68 % (D=40) and
# 77 % (D=20); MADRL-SA is below RSA by 80 % (D=40) and 34 % (D=20) (compared here at I=10).
name: ch3_loss_vs_uavs
thesis: "ch. 3, Fig. increase (packet loss vs I, J=40, D=20 and D=40)"
claim: >-
  I 3 -> 10 at J=40: -68 % (D=40), -77 % (D=20); MADRL-SA outperforms RSA by 80 % (D=40)
  and 34 % (D=20).
scenario: madrl_sa_paper
overrides:
  sensors.count: 40
sweep:
  fleet.count: [3, 4, 5, 6, 7, 8, 9, 10]
  sensors.queue_len: [20, 40]
policies:
  - {name: madrl_sa, algo: madrl_sa, episodes: 1000}
  - {name: rsa, heuristic: rsa}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: line, x: fleet.count, y: packet_loss, series: [policy, sensors.queue_len],
         title: "ch. 3: packet loss vs I at J=40"}
checks:
  - text: "D=40: I 3 -> 10"
    metric: packet_loss
    of: {policy: madrl_sa, fleet.count: 10, sensors.queue_len: 40}
    against: {policy: madrl_sa, fleet.count: 3, sensors.queue_len: 40}
    thesis_change_pct: -68
  - text: "D=20: I 3 -> 10"
    metric: packet_loss
    of: {policy: madrl_sa, fleet.count: 10, sensors.queue_len: 20}
    against: {policy: madrl_sa, fleet.count: 3, sensors.queue_len: 20}
    thesis_change_pct: -77
  - text: "D=40, I=10: MADRL-SA vs RSA"
    metric: packet_loss
    of: {policy: madrl_sa, fleet.count: 10, sensors.queue_len: 40}
    against: {policy: rsa, fleet.count: 10, sensors.queue_len: 40}
    thesis_change_pct: -80
  - text: "D=20, I=10: MADRL-SA vs RSA"
    metric: packet_loss
    of: {policy: madrl_sa, fleet.count: 10, sensors.queue_len: 20}
    against: {policy: rsa, fleet.count: 10, sensors.queue_len: 20}
    thesis_change_pct: -34
