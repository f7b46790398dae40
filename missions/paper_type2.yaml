# Paper scenario 3 — Type 2 local minimum: two cylinders side by side across the drone's way,
# symmetric about the line to the target, with a 0.6 m gap between them (narrower than the
# drone's safe passage). Their repulsions add up and balance the attraction in front of the
# gap: traditional APF stops there; the paper's weighted repulsion halves the push and walks
# the drone into the mouth of the gap, a new trap. robust follows the pair's boundary around.
version: 1
name: paper-type2
ground: null
goal: [40, 0, 10]
vehicles:
  - {id: uav0, role: leader, start: [0, 0, 10], system_id: 1}
obstacles:
  - {type: cylinder, center: [20.0, 3.3], radius: 3.0, height: 50.0}
  - {type: cylinder, center: [20.0, -3.3], radius: 3.0, height: 50.0}
planner:
  method: robust
