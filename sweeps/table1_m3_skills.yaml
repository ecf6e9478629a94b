# @package _global_
# Table 1, rows M3 and M3 (Oracle): the hierarchical baselines' skills. Each aux task of Rearrange
# is trained on its own as the main task (monolithic RL, its own reward, spawn distribution and
# horizon), 3 seeds each; the paper's M3 skills were trained for 100M steps each.
#
#   auxdistill-train -m +sweep=table1_m3_skills [scale=...]
#   (scale=paper scale.total_steps=100_000_000 for the paper's per-skill budget)
#
# The skills are then sequenced on the Rearrange episodes of Table 1 (same splits, same episodes):
#   m3:        a fixed plan without re-planning: pick -> place (the plan of easy episodes; it never
#              opens a receptacle, which is why M3 fails on hard episodes);
#   m3_oracle: the plan from the oracle plan state at the episode start: if the object starts in
#              the closed fridge: open_fridge -> pick_from_fridge -> place; in the open fridge:
#              pick_from_fridge -> place; in the closed cabinet: open_cabinet -> pick -> place;
#              otherwise pick -> place.
# A skill hands over when its goal holds in the plan state or its stage budget (the aux task's
# horizon) runs out. The evaluator (python -m auxdistill.m3) writes
# results/table1_methods/{m3,m3_oracle}/seed<k>/ (seed k uses skill seed k) in the run-directory
# format of docs/run_directory.md, so auxdistill-tables shows them as Table 1 rows. See the
# "M3 and M3 (Oracle)" section of docs/reproducing.md.
# Discount: 0.99 (ppo.gamma_main here), the discount these tasks learn with as aux tasks in every
# other table; the paper does not give the skills' (0.999 is for Rearrange's longer horizon).
defaults:
  - override /task: rearrange
  - override /aux: none
  - override /method: monolithic

sweep: table1_m3_skills
variant: ${task.name}

ppo:
  gamma_main: 0.99

hydra:
  sweeper:
    params:
      +sweep/table1_m3_skills@_global_: pick,place,open_fridge,open_cabinet,pick_from_fridge
      seed: 0,1,2
