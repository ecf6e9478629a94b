# @package _global_
# Table 2 (tab:ablation), "Robustness to Auxiliary Task Selection": AuxDistill with four aux sets
# on the smaller episode distribution of that section: easy episodes plus hard episodes with the
# object in the closed fridge (task=rearrange_fridge). Aux sets: all (pick, open fridge, place,
# pick from fridge), and all without pick from fridge / without open fridge / without pick.
#
#   auxdistill-train -m +sweep=table2_aux_sets                      # scale=cpu (the default)
#   auxdistill-train -m +sweep=table2_aux_sets scale=smoke          # smoke test
#   auxdistill-train -m +sweep=table2_aux_sets scale=paper scale.total_steps=100_000_000
#
# Seeds: 0 (the paper reports a single seed; add seeds with seed=0,1,2). Budget: set by `scale`,
# not here; the paper trained this ablation for 100M steps, hence the override above.
defaults:
  - override /task: rearrange_fridge
  - override /method: auxdistill

sweep: table2_aux_sets
variant: ${aux.name}

hydra:
  sweeper:
    params:
      aux: fridge_all,fridge_no_pick_from_fridge,fridge_no_open_fridge,fridge_no_pick
      seed: 0
