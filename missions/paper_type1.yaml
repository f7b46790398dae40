# Paper scenario 2 — Type 1 local minimum: one cylinder exactly on the line from the drone to
# its target, at the target's altitude. Attraction and the cylinder's repulsion are colinear
# and balance in front of it: traditional APF stops there. The Type 1 escape rotates the
# repulsion by θ = arcsin(r/ρ) about the vertical and the drone slides round the cylinder.
version: 1
name: paper-type1
ground: null
goal: [40, 0, 10]
vehicles:
  - {id: uav0, role: leader, start: [0, 0, 10], system_id: 1}
obstacles:
  - {type: cylinder, center: [20.0, 0.0], radius: 3.0, height: 50.0}
planner:
  method: robust
