# Thesis ch. 3, Fig. "velfig": per-waypoint velocities and trajectories of MADRL-SA with I=7,
# for 20 and 40 waypoints per loop. The claim is qualitative (UAVs keep low or moderate
# speeds with bursts of high speed, and differ from one another); the figure shows each
# UAV's track and horizontal speed over the first evaluation episode.
name: ch3_velocities
thesis: "ch. 3, Fig. velfig (velocities and trajectories, I=7, 20 and 40 waypoints)"
claim: >-
  With I=7 the UAVs choose different velocities per waypoint: mostly low or moderate with
  high speed at some waypoints, and a slow UAV covers a small part of its trajectory.
scenario: madrl_sa_paper
overrides:
  fleet.count: 7
sweep:
  fleet.trajectory.waypoints: [20, 40]
policies:
  - {name: madrl_sa, algo: madrl_sa, episodes: 1000}
seeds: [0]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: trajectories, series: [policy, fleet.trajectory.waypoints],
         title: "ch. 3: MADRL-SA, I=7"}
