# @package _global_
# Table 1, row Galactic (Berges et al. 2023): end-to-end monolithic RL trained in a kinematic
# simulation, then evaluated in the dynamic one. Here: monolithic RL on Rearrange's easy episodes
# (the object on an open receptacle or in the open fridge / cabinet), trained on this world's
# kinematic twin (sim.train_backend=kinematic, tasks/kinematic/) and evaluated, during training and
# at the end, in the scale's physics backend (physx_cpu, or physx_cuda at scale=paper). 3 seeds.
#
#   auxdistill-train -m +sweep=table1_galactic                      # scale=cpu (the default)
#   auxdistill-train -m +sweep=table1_galactic scale=paper          # the paper's budget
#
# Its runs are Table 1 runs (sweep: table1_methods), written beside the other rows in
# results/table1_methods/galactic/seed<k>. The paper's Galactic has Easy columns only (its row
# was trained and evaluated on easy episodes); so has ours. Galactic itself ran more than 1e9 steps
# at ~100k steps/s; the budget here is the scale's, as for every other row.
defaults:
  - override /task: rearrange
  - override /method: monolithic

sweep: table1_methods
variant: galactic

task:
  difficulty: easy

sim:
  train_backend: kinematic

hydra:
  sweeper:
    params:
      seed: 0,1,2
