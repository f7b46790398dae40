# Paper scenario 4 — Table 3: a leader and five followers from (0, 0, 0) to (72, 73, 40)
# through five cylinders and one cone. Followers start exactly on their slots (offsets are
# Table 3's initial positions minus the leader's). The obstacles are ours (the paper gives
# none): cylinders close to the diagonal so the formation must split and re-form around them,
# one almost on the leader's line (a Type 1 trap for traditional APF), and a cone 1.5 m from
# the goal (target unreachability). Paper-exact: no ground, followers below z = 0.
version: 1
name: paper-formation
ground: null
goal: [72, 73, 40]
vehicles:
  - {id: leader, role: leader, start: [0, 0, 0], system_id: 1}
  - {id: f1, role: follower, start: [-3, 0, 1.5], slot: {offset: [-3, 0, 1.5]}, system_id: 2}
  - {id: f2, role: follower, start: [-3, 0, -1.5], slot: {offset: [-3, 0, -1.5]}, system_id: 3}
  - {id: f3, role: follower, start: [-6, 0, 3], slot: {offset: [-6, 0, 3]}, system_id: 4}
  - {id: f4, role: follower, start: [-6, 0, 0], slot: {offset: [-6, 0, 0]}, system_id: 5}
  - {id: f5, role: follower, start: [-6, 0, -3], slot: {offset: [-6, 0, -3]}, system_id: 6}
obstacles:
  - {type: cylinder, center: [13.69, 15.30], radius: 3.0, height: 50.0}
  - {type: cylinder, center: [27.0, 21.0], radius: 2.5, height: 45.0}
  - {type: cylinder, center: [36.0, 40.5], radius: 3.0, height: 55.0}
  - {type: cylinder, center: [50.0, 47.0], radius: 2.0, height: 50.0}
  - {type: cylinder, center: [58.0, 63.0], radius: 3.5, height: 60.0}
  - {type: cone, center: [75.16, 76.20], radius: 9.0, height: 60.0}
planner:
  method: robust
