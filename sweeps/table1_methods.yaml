# @package _global_
# Table 1 (tab:rearrange): AuxDistill and the RL baselines on Rearrange, easy + hard episodes (the
# object on an open receptacle, or inside the closed fridge / cabinet), 3 seeds each.
#
#   auxdistill-train -m +sweep=table1_methods                       # scale=cpu (the default)
#   auxdistill-train -m +sweep=table1_methods scale=smoke seed=0    # smoke test, one seed
#   auxdistill-train -m +sweep=table1_methods scale=paper           # the paper's budget
#
# Seeds: 0, 1, 2. Budget: set by `scale` and deliberately not here (scale=paper: 475M env steps
# over all tasks, aux-task steps included, as in the paper; smoke/cpu: see conf/scale/). The paper
# gave RL Curriculum 500M (200M aux + 300M main) and stopped Monolithic RL at 100M; here every
# method gets the same budget (RL Curriculum's split is method.curriculum_aux_fraction).
#
# M3 / M3 (Oracle) rows: skills trained by the sweep table1_m3_skills, sequenced at evaluation
# time by `python -m auxdistill.m3` (see that file). Skill Transformer and Galactic are cited
# numbers only (auxdistill-tables with_paper=true).
defaults:
  - override /task: rearrange
  - override /aux: rearrange_all

sweep: table1_methods
variant: ${method.name}

hydra:
  sweeper:
    params:
      method: auxdistill,no_distill,monolithic,rl_curriculum
      seed: 0,1,2
