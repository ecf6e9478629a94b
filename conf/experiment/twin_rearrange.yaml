# @package _global_
# The main-task comparison on the kinematic twin (issue "A kinematic twin"): experiment=cpu_rearrange
# (Rearrange easy, the five aux tasks, ppo=small_budget) trained and evaluated on the twin at
# scale=twin_rearrange (20M env steps). Compare method=auxdistill | no_distill | monolithic; the
# final policies are then evaluated in physx with auxdistill-eval ... sim_backend=physx_cpu.
defaults:
  - cpu_rearrange
  - override /sim: kinematic
  - override /scale: twin_rearrange
# The arm rests tucked, physx (the transfer protocol's evaluation) keeps ManiSkill's self-colliding
# Fetch and its base pressing on furniture, any wrong grasp ends an Open task, a held handle holds
# nothing, and the force limit is 30 kN on the step's largest force for every task, as when the
# committed seed-0 runs of results/learning/twin_rearrange were trained (before world.rest_pose=forward,
# world.self_collision=false, world.open_grasp_rule=first_grasp, world.force_rule=accumulated with a
# 10 kN limit for the skills, world.handle_hold=constraint and world.base_motion=navmesh became the
# defaults), so further seeds stay comparable.
world:
  rest_pose: tucked
  self_collision: true
  open_grasp_rule: any_grasp
  force_rule: instant
  handle_hold: free
  base_motion: physical
sim:
  skill_force_threshold: 30000.0
